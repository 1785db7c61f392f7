"""The mission simulator: layouts, routes, rendering and writing.

* :mod:`.run` - ``simulate``: a route driven through a layout, every error drawn, the logs;
  the result (:mod:`.simulated`) renders its images on request; :mod:`.timeline` is the
  robot's true motion and range rays, :mod:`.sensors` the IMU, odometry and range models;
* :mod:`.layouts` - random planar layouts; :mod:`.route` - the routes driven;
* :mod:`.render` - ray-cast junction images: :mod:`.junction` (the scene), :mod:`.raycast`
  (rays through the union of solids), :mod:`.shading` (the walls' look),
  :mod:`.camera_model` (optics, exposure, noise);
* :mod:`.textures` - wall textures: :mod:`.tiles` (tiles and sampling), :mod:`.wall_synthesis`
  (procedural), :mod:`.texture_photos` with :mod:`.photos` (cut from real pipe photos);
* :mod:`.write` - the mission written in the folder form with its truth; :mod:`.readback` -
  its header judged by the mission reader before anything is rendered;
* :mod:`.scenes` - random rendered junctions for tests and benchmarks; :mod:`.synthetic` -
  observation-level simulation (no images).
"""

__all__ = [
    "camera_model",
    "junction",
    "layouts",
    "photos",
    "raycast",
    "readback",
    "render",
    "route",
    "run",
    "scenes",
    "sensors",
    "shading",
    "simulated",
    "synthetic",
    "texture_photos",
    "textures",
    "tiles",
    "timeline",
    "wall_synthesis",
    "write",
]
