"""Junction identification and the topological map.

* :mod:`.observe` - what identification sees of each visit (exits, IMU heading, odometry);
* :mod:`.appearance` - panorama descriptors and their similarity;
* :mod:`.identify` - every visit a new or a known junction (the methods by name);
* :mod:`.build_map` - the map of an identified mission, with :mod:`.embed` (node positions);
* :mod:`.mission_map` - the three above run over a mission's panoramas and exits;
* :mod:`.graph_io` - map.json, map.graphml, map.geojson; :mod:`.plot` - map.png.
"""

__all__ = ["appearance", "build_map", "embed", "graph_io", "identify", "mission_map", "observe", "plot"]
