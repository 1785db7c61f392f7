"""Panorama stitching and exit detection: the maths, pure (arrays in, results out).

* :mod:`.stitch` - a visit's images into one 360° panorama (:mod:`.cylinder`, :mod:`.burst`,
  :mod:`.ncc` underneath);
* :mod:`.detect_exits` - the pipe exits seen in a panorama, by the method ``exits.method``
  names: :mod:`.exits_profile` (default) or :mod:`.exits_template` (the thesis's baseline).

Running them over a mission, with records and resumption, is :mod:`pipetopo.pipeline`.
"""

__all__ = ["burst", "cylinder", "detect_exits", "exits_profile", "exits_template", "ncc", "stitch"]
