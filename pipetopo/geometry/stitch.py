"""Stitching a junction's burst of images into one 360° panorama.

Two methods (``stitch.method``):

``cylinder`` (default)
    Undistort, mask the occluded rows and warp every image onto a cylinder (constant pixels
    per degree, :mod:`pipetopo.geometry.cylinder`); align each image with the next by
    zero-mean NCC over the overlap, computed with FFTs along the rows and searched around the
    nominal (or logged) pan step, with sub-pixel parabolic peak refinement; close the loop
    (the steps of a full turn add up to 360°: the residual is reported and spread); compensate
    exposure by per-image gains fitted over the overlaps; feather the seams.
``thesis``
    The thesis's Algorithm 5: the overlapping strip of each new raw image (no undistortion, no
    cylinder) is matched by NCC against the leading region of the growing strip (where the
    nominal turn puts it, widened by ``search_deg``) and the new columns appended; the strip is
    cut where the first image reappears and taken as 360° wide (no loop residual spread).

The cylinder method's warps and its steps are here, its alignment and loop closure in
:mod:`pipetopo.geometry.align`, its exposure gains and blending in
:mod:`pipetopo.geometry.composite`; the thesis method is :mod:`pipetopo.geometry.stitch_thesis`;
both return a :class:`pipetopo.geometry.panorama.Panorama`.

Before either, the burst's own evidence corrects its capture pattern (:mod:`pipetopo.geometry.burst`):
capture times give the steps of unlogged pans (a dropped frame), a repeated image is left out
(a stalled servo), and with unlogged pans a wide alignment search replaces nominal steps that fail
their check where strong matches say so. A burst that still does not close the circle is flagged
(``Panorama.closes_circle``, ``Panorama.weight``). Where what every image shows alike (a big
burned-in overlay) is a large share of the views, they are aligned less it
(:func:`pipetopo.geometry.burst_repeats.static_fraction`) and its pixels are left out of the
composite where other images see past them (:func:`pipetopo.geometry.composite.overlay_mask`).

Frames: yaws are the camera's pan relative to the robot body at capture start (deg, CCW);
panorama column ``x`` looks at heading ``heading_left_deg - x / px_per_deg`` (mission frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.errors import StageError
from pipetopo.geometry import align, burst, burst_images, burst_repeats, stitch_thesis
from pipetopo.geometry.align import (  # noqa: F401  (also stitch.* for callers and tests)
    alignment_bands,
    close_loop,
    prepare_for_alignment,
)
from pipetopo.geometry.burst_images import image_problem  # noqa: F401  (stitch.image_problem for tests)
from pipetopo.geometry.composite import (
    composite,
    composite_without,
    exposure_gains,
    flat_field,
    gap_warning,
    hidden_warning,
    overlay_mask,
)
from pipetopo.geometry.cylinder import cylinder_maps, native_px_per_deg, warp  # noqa: F401  (stitch.warp for callers)
from pipetopo.geometry.ncc import prepare_band, shift_ncc  # noqa: F401  (stitch.shift_ncc for tests)
from pipetopo.geometry.panorama import Panorama, all_yaws, nominal_steps, panorama_width  # noqa: F401
from pipetopo.mission.model import Camera


def _coverage(cyclic: np.ndarray, hfov_deg: float) -> str:
    """What a burst of cyclic steps ``cyclic`` (deg, unsigned, the closing one last) sees, in
    words: the steps themselves, not their median (of 30° and 330° steps, 180° is neither)."""
    seen = float(np.sum(np.minimum(cyclic, hfov_deg)))
    steps = cyclic[:-1]
    if steps.size == 0:
        between = "one image sees"
    elif float(np.ptp(steps)) < 0.05:
        between = f"{steps.size + 1} images {float(steps[0]):.1f}° apart see"
    else:
        between = f"{steps.size + 1} images {float(steps.min()):.1f}° to {float(steps.max()):.1f}° apart see"
    return (
        f"{between} {seen:.0f}° of the circle with a {hfov_deg:.1f}° field of view "
        f"(the widest gap between them {float(cyclic.max()):.1f}°)"
    )


def _check_pattern(pans: np.ndarray, camera: Camera, visit: str, warnings: list[str]) -> float:
    """Check the pans of the images kept (repeats left out); return the direction (+1 CCW, -1 CW).

    A pattern whose usual step leaves gaps wider than the field of view is an error; one
    larger gap (a dropped frame, a stall) is a burst that does not close, said in ``warnings``.
    """
    steps = np.diff(pans)
    direction = 1.0 if float(np.sum(steps)) >= 0 else -1.0
    if np.any(steps * direction <= 0):
        raise StageError(f"visit {visit}: camera pans are not monotonic ({np.round(pans, 1).tolist()})")
    if abs(pans[-1] - pans[0]) >= 360.0:
        span = abs(pans[-1] - pans[0])
        raise StageError(f"visit {visit}: camera pans span {span:.1f}°, more than one turn")
    cyclic = np.abs(nominal_steps(pans, direction))
    usual = float(np.median(cyclic))
    largest = float(np.max(cyclic))
    if usual >= camera.hfov_deg:
        raise StageError(f"visit {visit}: burst does not cover 360°: {_coverage(cyclic, camera.hfov_deg)}")
    if largest >= camera.hfov_deg:
        warnings.append(
            f"the burst does not close the circle: a {largest:.1f}° step between images is "
            f"wider than the {camera.hfov_deg:.1f}° field of view"
        )
    return direction


def _align_burst(
    images: list[np.ndarray],
    usable: list[int],
    nominal: np.ndarray,
    direction: float,
    camera: Camera,
    config: StitchConfig,
    pan_logged: bool,
    warnings: list[str],
    warped: burst_images.Warped,
) -> tuple[list[align.PairAlignment], np.ndarray, bool, bool]:
    """Align every cyclically consecutive pair of the usable images on the best projection
    cylinder, with the wide search where unlogged pans fail their pattern check.

    ``nominal``: (len(usable),) nominal steps (deg). Returns the pair alignments, the nominal
    steps as the fusion's prior (the wide search's steps where it overruled the pattern),
    whether the pattern broke with no steps that close the turn and whether the views were
    aligned less their static part.
    """
    scale = warped.scale
    search = config.search_logged_deg if pan_logged else config.search_deg

    # Where every image shows a big overlay alike, the alignment would match the overlay
    # (a zero turn): it aligns on the views less it, on every cylinder (decided on the first).
    # The infinite cylinder's static part serves both (made once).
    part = burst_repeats.static_part(warped.bands[math.inf], usable)
    share = burst_repeats.static_fraction(warped.bands[math.inf], usable, part)
    static = share >= burst_repeats.STATIC_ALIGN_FRACTION
    if static:  # said: exits behind a big overlay may still be missed or off (docs/benchmarks.md)
        warnings.append(
            f"{share:.0%} of every view is the same in all images (a burned-in overlay, or the "
            "robot's body): aligned on the views less it; exits it covers may be missed or off"
        )

    def align_on(radius: float) -> align.OnCylinder:
        """The alignment of the burst on the cylinder of ``radius`` (m; ``math.inf``: around the
        optical centre), keyed by unmeasured pairs and |loop sum - 360°| (deg)."""
        raw = warped.bands.get(radius)
        if raw is None:  # a radius the scan reached beyond those warped up front
            raw = align.alignment_bands(images, usable, camera, config, scale, warped.axis_offset_m, radius)
        if static:
            raw = burst_repeats.views_less_static(raw, usable, part if radius == math.inf else None)
        # Each band serves two pairs (and the wide search): transformed once, the same numbers.
        bands = {i: prepare_band(raw[i]) for i in usable}
        pairs = align.align_loop(bands, usable, nominal, scale, search, config)
        miss = abs(sum(p.step_deg for p in pairs) - direction * 360.0)
        return align.OnCylinder((sum(not p.measured for p in pairs), miss), pairs, bands)

    # With the optical centre off the turning axis, near walls shift more than the turn
    # (parallax): alignment on cylinders around the axis at a few wall distances (align.radii_tried).
    best = align.best_radius(align_on, align.radii_tried(warped.axis_offset_m, config), config)
    alignments = best.pairs
    # Logged pans are the evidence of the turn themselves: only a nominal pattern is searched.
    broken = False
    if not pan_logged and burst.pattern_fails(alignments, direction, config):
        check = burst.wide_search(alignments, nominal, best.bands, usable, direction, scale, config, warnings)
        wide = check.steps
        broken = check.broken and wide is None
        if wide is not None:
            # Where the search overruled the pattern, the pattern is no prior for the fusion.
            nominal = np.where(
                [w is not a for w, a in zip(wide, alignments, strict=True)],
                [w.step_deg for w in wide],
                nominal,
            )
            alignments = wide
        elif broken:
            warnings.append(
                "the burst does not close the circle: its matches contradict the capture "
                "pattern and no steps the search found close the turn"
            )
    return alignments, nominal, broken, static


def _stitch_cylinder(
    images: list[np.ndarray],
    usable: list[int],
    pans: np.ndarray,
    direction: float,
    camera: Camera,
    heading: float,
    config: StitchConfig,
    visit: str,
    pan_logged: bool,
    warnings: list[str],
    warped: burst_images.Warped,
) -> Panorama:
    """The cylinder method on a planned burst: align (:func:`_align_burst`), close the loop,
    compensate exposure and composite.

    ``images``: all n images (H, W), uint8 or float32 0..1
    (:func:`pipetopo.geometry.burst_images.screen_images`);
    ``usable``: the kept ones' indices in capture order; ``pans``: (n,) pans (deg, CCW,
    relative to the body) after the plan;
    ``direction`` +1 CCW / -1 CW; ``heading``: body heading at capture start (deg, mission
    frame); ``warnings`` is extended; ``warped``: the kept images'
    warps (:func:`pipetopo.geometry.burst_images.warp_kept`).
    """
    width, px_per_deg = align.panorama_scale(camera, config)
    maps = cylinder_maps(camera, px_per_deg)
    count = len(usable)
    nominal = nominal_steps(pans[usable], direction)
    alignments, nominal, broken, static = _align_burst(
        images, usable, nominal, direction, camera, config, pan_logged, warnings, warped
    )
    steps = np.array([p.step_deg for p in alignments])
    measured = np.array([p.measured for p in alignments])
    for k, result in enumerate(alignments):
        if not result.measured:
            warnings.append(
                f"images {usable[k]}->{usable[(k + 1) % count]}: {align.NO_MATCH} (NCC {result.ncc:.2f}); "
                f"nominal {nominal[k]:.1f}° step kept"
            )
    sigma = config.pan_logged_sigma_deg if pan_logged else config.pan_sigma_deg
    parallax = len(align.radii_tried(warped.axis_offset_m, config)) > 1
    closed, residual = align.close_loop(
        steps, measured, nominal, direction, sigma, config.min_step_sigma_deg, parallax=parallax
    )
    # Closed: the images overlap all round and no evidence says the pattern broke unrecovered
    # (weak or missing matches alone are not such evidence: dark bursts have many).
    covered = float(np.max(np.abs(closed))) < camera.hfov_deg - config.min_overlap_deg
    closes = covered and not broken
    if abs(residual) > config.max_loop_residual_deg:
        warnings.append(f"loop residual {residual:.2f}° exceeds {config.max_loop_residual_deg:g}°")
    yaw = {usable[0]: float(pans[usable[0]])}
    for k in range(1, count):
        yaw[usable[k]] = yaw[usable[k - 1]] + float(closed[k - 1])
    cylinders = {i: warped.cylinders[i] for i in usable}
    gains = np.ones(len(images))
    if config.exposure_compensation:
        solved = exposure_gains(cylinders, usable, closed, maps)
        for k, i in enumerate(usable):
            gains[i] = solved[k]
    heading_left = float(np.mod(heading + yaw[usable[0]] + maps.centre_col / px_per_deg, 360.0))
    placing = (cylinders, maps, {i: heading + yaw[i] for i in usable}, gains, heading_left, width)
    # A static part big enough to drive the alignment is also kept out of the panorama where
    # other images see past it (below the bound nothing changes: no overlay to speak of).
    overlay = overlay_mask(cylinders, maps) if static else None
    if overlay is not None and overlay.any():
        flat = flat_field(cylinders, maps, overlay)
        image, valid, hidden = composite_without(*placing, px_per_deg, config.feather, overlay, flat)
        hidden_warning(hidden, px_per_deg, warnings)
    else:
        image, valid = composite(*placing, px_per_deg, config.feather)
    gap_warning(valid, px_per_deg, heading_left, warnings)
    return Panorama(
        visit,
        image,
        valid,
        px_per_deg,
        heading_left,
        all_yaws(yaw, pans),
        residual,
        "cylinder",
        tuple(warnings),
        closes,
        1.0 if closes else config.open_burst_weight,
    )


# ---------------------------------------------------------------------------------------------
# The stage
# ---------------------------------------------------------------------------------------------


def run(
    images: Sequence[np.ndarray],
    pans_deg: Sequence[float] | np.ndarray,
    camera: Camera,
    heading_deg: float | None,
    config: StitchConfig,
    visit: str = "",
    pan_logged: bool = False,
    axis_offset_m: float = 0.0,
    times_s: Sequence[float] | None = None,
) -> Panorama:
    """Stitch one visit's burst into a 360° panorama.

    Parameters
    ----------
    images
        n greyscale images, each (camera.height, camera.width), uint8 or float 0..1, in
        capture order.
    pans_deg
        (n,) camera pan of every image relative to the body at capture start (deg, CCW), logged
        or nominal; monotonic over less than one turn.
    camera
        The junction camera.
    heading_deg
        IMU heading of the body at capture start (deg, mission frame); None gives headings
        relative to the body (0).
    config
        The ``stitch:`` section.
    visit
        The visit's name, for messages.
    pan_logged
        Whether the pans were logged (a narrower search window and a tighter prior).
    axis_offset_m
        Distance of the optical centre in front of the turning axis (m, ``capture.axis_offset_m``).
    times_s
        (n,) capture times (s, frames.csv's ``t``), or None: with unlogged pans, a gap of k
        usual intervals is taken as k pan steps (dropped frames), see :mod:`pipetopo.geometry.burst`.

    Returns
    -------
    Panorama

    Raises
    ------
    StageError
        When the burst cannot make a 360° panorama: one image, a capture pattern whose usual
        step is wider than the field of view, or fewer than two usable images (blank,
        saturated and repeated ones are left out with a warning). A single gap wider than the
        field of view (a dropped frame, a stall) gives a panorama with ``closes_circle`` False.
    ValueError
        On arrays of the wrong shape, non-finite pixels or non-finite pans.
    """
    arrays, given = burst_images.check_inputs(images, pans_deg, camera, visit)
    warnings: list[str] = []
    # The bands on the infinite cylinder serve the repeat check and the first alignment; the
    # other warps wait until the plan says which images are kept and the pattern is sound.
    scale = align.align_scale(camera, config)
    sources, usable, bands = burst_images.screen_images(arrays, camera, config, scale, warnings)
    plan = burst.plan_burst(given, times_s, pan_logged, bands, usable, config, scale)
    warnings.extend(plan.warnings)
    repeated = {image for image, _ in plan.repeats}
    pans = plan.pans_deg
    kept_pans = pans[[i for i in range(pans.size) if i not in repeated]]
    direction = _check_pattern(kept_pans, camera, visit, warnings)
    usable = list(plan.kept)
    if len(usable) < 2:
        raise StageError(f"visit {visit}: fewer than two usable images ({len(usable)} of {len(sources)})")
    gap = float(np.max(np.abs(nominal_steps(pans[usable], direction))))
    if gap >= camera.hfov_deg and not any("does not close the circle" in w for w in warnings):
        warnings.append(f"left-out images leave a {gap:.0f}° step, wider than the field of view")
    heading = 0.0 if heading_deg is None else float(heading_deg)
    if config.method == "thesis":
        floats = [burst_images.as_float(image) for image in sources]
        return stitch_thesis.run(floats, usable, pans, direction, camera, heading, config, visit, warnings)
    warped = burst_images.warp_kept(sources, usable, bands, camera, config, axis_offset_m, scale)
    return _stitch_cylinder(
        sources,
        usable,
        pans,
        direction,
        camera,
        heading,
        config,
        visit,
        pan_logged,
        warnings,
        warped,
    )
