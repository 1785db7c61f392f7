# pipetopo default configuration: every tunable of every stage, with its meaning and unit.
# A partial YAML given with --config is merged over this file; --set section.key=value applies
# last. Unknown keys are an error. Angles are degrees, lengths metres, times seconds.

mission:
  # Loading also checks each value against what a pipe robot can produce (principal point inside
  # the image, each half field of view <= 85 deg, yaw rate <= 20 rad/s, speed <= 5 m/s, ...):
  # fixed bounds, not settings; docs/usage.md "What is checked at load" gives each and why.
  # MCAP form: a new visit begins where two consecutive images are more than this apart (s).
  visit_gap_s: 3.0
  # Largest image (width x height, pixels) that is ever decoded; checked from the file header
  # first, so a decompression bomb is refused before it is decoded.
  max_image_pixels: 25000000
  # Largest burst (images x width x height, pixels) of one visit: the stitcher holds every image
  # of a burst and its float cylinder warp at once (about 5 bytes per pixel), so this bounds its
  # memory (200 M pixels: about 1 GB) before anything is decoded.
  max_visit_pixels: 200000000
  # MCAP form: largest chunk (bytes, decompressed) read from a bag; rosbag2 writes chunks of about
  # 1 MB, so a chunk record claiming more is taken as damage before anything is allocated.
  max_chunk_bytes: 268435456
  # MCAP form: topic names (contract section 1b).
  topics:
    # sensor_msgs/msg/CompressedImage (png or jpeg): the images.
    image_compressed: /camera/image/compressed
    # sensor_msgs/msg/Image (mono8, rgb8, bgr8): the images, if there is no compressed topic.
    image_raw: /camera/image_raw
    # sensor_msgs/msg/CameraInfo: intrinsics, where mission.yaml has no camera.
    camera_info: /camera/camera_info
    # sensor_msgs/msg/JointState, position[0] in rad: camera pan per image.
    pan: /camera/pan
    # sensor_msgs/msg/Imu: heading from orientation, else integrated angular_velocity.z.
    imu: /imu
    # nav_msgs/msg/Odometry: path length is the length of the pose track.
    odometry: /odom
    # sensor_msgs/msg/Range: the forward time-of-flight range.
    range_front: /range/front
    # sensor_msgs/msg/Range: the left time-of-flight range.
    range_left: /range/left
    # sensor_msgs/msg/Range: the right time-of-flight range.
    range_right: /range/right

render:
  # Simulator renderer: a lamp at the camera lights the pipe walls (Lambertian); values below
  # are linear radiance units where a white wall at lamp_reference_m, lit head-on, is lamp_power.
  # Lamp radiance on a surface lamp_reference_m away, at normal incidence (linear units).
  lamp_power: 1.0
  # Distance at which the lamp gives lamp_power (m).
  lamp_reference_m: 0.1
  # Lamp fall-off: irradiance goes as (lamp_reference_m / distance) ** falloff_exponent (2 = inverse square).
  falloff_exponent: 2.0
  # Lamp beam shape: irradiance times cos(angle off the optical axis) ** this (0 = uniform).
  lamp_beam_exponent: 1.0
  # Ambient light as a fraction of lamp_power, reaching every surface regardless of distance.
  ambient: 0.004
  # Camera gain applied to radiance before gamma (dimensionless), on top of auto-exposure.
  exposure: 1.0
  # Auto-exposure: the gain puts this percentile of a visit's radiance (over all its images,
  # body rows excluded) at auto_exposure_level; 0 = off (fixed gain). Percent, 0..100.
  auto_exposure_percentile: 99.0
  # Linear level (0..1 of full scale) that percentile is exposed to.
  auto_exposure_level: 0.35
  # Largest auto-exposure gain reached by exposure time alone (noise-free); the camera gets any
  # further gain by amplifying, noise included, so a weak lamp or a dark chamber is noisier.
  auto_exposure_max_gain: 10.0
  # Veiling glare: this fraction of the image's blurred radiance is added back (lens flare,
  # haze), so openings read dark grey rather than black, as in real footage (dimensionless).
  flare: 0.02
  # Extent of the glare blur, Gaussian standard deviation as a fraction of the image width.
  flare_radius: 0.15
  # Standard deviation of the log exposure change between visits (auto-exposure; dimensionless).
  exposure_jitter_visit: 0.15
  # Standard deviation of the log exposure change between images of one visit (dimensionless).
  exposure_jitter_image: 0.03
  # Display gamma: output = linear ** (1 / gamma).
  gamma: 2.2
  # Vignetting strength: 0 none, 1 full cos^4 fall-off towards the image corners.
  vignetting: 0.5
  # Optical blur, Gaussian standard deviation (pixels; 0 = none).
  blur_sigma_px: 1.0
  # Sensor read noise, standard deviation in linear units (0..1 full scale).
  noise_read: 0.002
  # Sensor shot noise: variance added per unit of linear signal (linear units).
  noise_shot: 0.0008
  # JPEG quality of the delivered images, 1..100 (0 = no compression, lossless PNG).
  jpeg_quality: 0
  # Height of the optical centre above the pipe axis (m; negative = below the axis).
  camera_height_m: 0.0
  # Scale of every texture feature size (aggregate, bricks, mottling; dimensionless).
  texture_scale: 1.0
  # Scale of every material's texture contrast (dimensionless).
  texture_contrast: 1.3
  # Darkening at the centre of a pipe joint (fraction of the wall albedo removed, 0..1).
  joint_depth: 0.5
  # Width of a pipe joint's dark ring along the pipe axis (m).
  joint_width_m: 0.012
  # Albedo of deposits at the invert relative to a mid-grey wall (dimensionless).
  sediment_albedo: 0.35
  # Grey level of the robot body silhouette in the occluded bottom rows (linear, 0..1).
  body_level: 0.003
  # A folder of forward-looking pipe photos (CCTV frames, .png or .jpg) whose near walls texture
  # the rendered pipe and chamber walls instead of the procedural material (its mean albedo is
  # kept; texture_contrast scales the photos' detail, texture_scale does not apply: a photo
  # pixel is laid at about 1 mm); null = procedural. Relative paths are taken from the working
  # directory. E.g. ../shared/data/sewer-cctv.
  wall_photos: null

stitch:
  # Panorama method: cylinder (undistort, cylinder warp, NCC alignment by FFT, loop closure,
  # exposure compensation, feathered seams) | thesis (the thesis's Algorithm 5 baseline).
  method: cylinder
  # Panorama scale in pixels per degree of heading; null = the camera's own resolution at the
  # optical axis (fx * pi / 180). Rounded so that one turn is a whole number of pixels.
  px_per_deg: null
  # Half-width of the search window around the nominal pan step when pans are not logged (deg).
  search_deg: 8.0
  # Half-width of the search window around a logged pan step (deg).
  search_logged_deg: 3.0
  # Smallest overlap between two images that is aligned; less keeps the nominal step (deg).
  min_overlap_deg: 4.0
  # Smallest peak NCC (-1..1) accepted as a match; weaker keeps the nominal step and warns.
  min_ncc: 0.2
  # Rows averaged together before alignment (1 = none); speed, without losing horizontal detail.
  align_row_bin: 4
  # Images are aligned at most at this scale (pixels per degree; sub-pixel peak refinement
  # keeps the steps to a few hundredths of a degree), whatever the panorama's scale.
  align_max_px_per_deg: 3.0
  # Gaussian noise blur before alignment, standard deviation (cylinder pixels; 0 = none).
  smooth_px: 1.0
  # High-pass before alignment: subtract a Gaussian blur of this standard deviation (deg), so
  # what turns with the camera (lamp beam, vignetting) does not pull the match to zero shift.
  highpass_deg: 2.0
  # With the optical centre off the turning axis (capture.axis_offset_m > 0), near walls move
  # more than the turn (parallax): alignment is also tried on cylinders around the turning axis
  # at these wall distances (m, strictly increasing, > 0; [] = no parallax search), keeping the
  # one with the fewest unmatched image pairs, then the smallest miss of the loop sum from 360°.
  parallax_radii_m: [0.1, 0.15, 0.25, 0.4, 0.7, 1.5]
  # Which of those radii are aligned on: all | nearest-first (infinity, then from the nearest
  # wall outwards until two radii in a row do no better than the best so far, radii where no
  # pair matches not counted: the choice of all on every recorded and held-out burst, not a
  # guarantee; 9 % fewer alignments on rendered bursts, 17-31 % less stitching CPU on the
  # sample missions; docs/speed.md).
  parallax_search: nearest-first
  # Standard deviation of the error of a nominal pan step (deg): the prior the measured steps
  # are fused with.
  pan_sigma_deg: 1.0
  # The same for a logged pan step (deg).
  pan_logged_sigma_deg: 0.1
  # Floor of a measured step's standard deviation (deg); a measured step's own uncertainty is
  # judged from how far the measured loop misses 360°.
  min_step_sigma_deg: 0.05
  # Fit one exposure gain per image over the overlaps (true/false).
  exposure_compensation: true
  # Feather the seams (blend weight grows with distance from an image's edge); false = average.
  feather: true
  # A loop residual (aligned steps minus 360°) larger than this gives a warning (deg).
  max_loop_residual_deg: 3.0
  # An image whose grey-level standard deviation is below this is blank and left out (0..1).
  blank_std: 0.004
  # An image with more than this fraction of pixels at full scale is saturated and left out.
  saturated_fraction: 0.5
  # thesis method: width of the matched strip of each new image, as a fraction of the nominal
  # overlap with the previous image (0..1).
  thesis_template_fraction: 0.8
  # Bursts that break their capture pattern (docs/benchmarks.md, "Bursts"). Two consecutive
  # images whose band-passed views correlate at least this much without any shift (NCC, 0..1)
  # are one view taken twice (a stalled servo): the later is left out and, for nominal pans,
  # every later image is taken one step back. Measured: repeats 0.60 to 1, neighbours at most
  # 0.23 (one step apart, 6 to 36 images a turn). What every image shows alike (a burned-in
  # text overlay, the robot's body) raises neighbours to 0.4-0.9: such a pair is kept where,
  # less the burst's static part, it matches better a pan step on, or no longer looks alike in
  # a burst that turned (geometry.burst_repeats: STATIC_NCC, STATIC_KEPT, TURNED_NCC;
  # docs/benchmarks.md, "Repeats and what every image shows"). Where that part is a large
  # share of the views (STATIC_ALIGN_FRACTION), they are aligned less it too ("Overlays in
  # the alignment").
  repeat_ncc: 0.4
  # A logged pan step smaller than this fraction of the usual step is a stall as well (0..1).
  repeat_pan_fraction: 0.25
  # Unlogged pans: a capture-time gap within this much (in usual gaps) of k whole steps spans
  # k pan steps, i.e. k - 1 dropped frames; irregular times are not used (0..0.5).
  time_step_tolerance: 0.25
  # Unlogged pans: where the nominal steps fail their check (a pair without a match, or a loop
  # residual over max_loop_residual_deg), search every pair over all overlaps and, where strong
  # matches say the pattern broke, keep the candidates whose steps add up to 360° with the best
  # total NCC (true/false; false: the search only flags such a burst as not closing).
  wide_search: true
  # Smallest overlap the wide search matches (deg): smaller overlaps give chance peaks.
  wide_min_overlap_deg: 10.0
  # A step the wide search puts in place of the nominal one needs at least this peak NCC, a
  # whole number of steps (within a quarter) from the nominal step, as a dropped frame or a
  # stall gives; such a match is also what says the pattern broke (0..1). Chosen on tune seeds
  # with sim-hard renders (docs/benchmarks.md, "Bursts"): all 269 normal sim-hard bursts
  # unchanged and unflagged, all 33 faulty default-preset bursts without times recovered.
  wide_min_ncc: 0.6
  # ... and must beat its pair's windowed peak by this much NCC, as the chosen steps must beat
  # the nominal steps' total NCC (0..1).
  wide_margin: 0.1
  # Weight of a burst that does not close the circle (a gap no image bridges; unlogged pans:
  # also strong matches that contradict the pattern with no closed set of steps), for the stages
  # after stitching: the record's "weight" (1 for a closed burst), "closes_circle" false (0..1).
  open_burst_weight: 0.5

exits:
  # Exit detector: profile (circular darkness profile over heading, multi-scale, sub-degree)
  # | template (the thesis's Algorithm 7 baseline: blurred panorama, NCC with an exit template).
  method: profile
  # profile: half-height of the band of elevations around the horizon that is averaged per
  # heading (deg); the open ends of pipes all lie on the horizon, and a narrow band keeps a
  # small opening in a large manhole from being diluted by the wall above and below it.
  band_deg: 3.0
  # profile: circular smoothing scales of the profile, Gaussian standard deviations (deg); the
  # first finds candidate exits, later (finer) ones place them.
  smooth_deg: [2.0, 0.5]
  # profile: smallest depth of an exit, its darkening relative to the walls either side
  # (natural log of the brightness ratio; 0.7 = half as bright).
  min_depth: 0.5
  # profile: smallest darkness of an exit's floor below the upper quartile of the profile,
  # the lit walls (natural log). A pipe's open end shows its unlit far field, darker than the
  # chamber's walls; a stain or a shaded stretch of wall is only darker than its neighbours.
  # Measured on 300 rendered visits: true exits >= 0.75, wall dips <= 0.57.
  min_darkness: 0.65
  # profile: two pipe ends that abut (a 45° branch in a fitting, two pipes 15-25° apart) can be
  # parted by a web only a little brighter than their floors, lit obliquely: a dip at least
  # this deep but shallower than min_depth is an exit when its floor lies split_darkness below
  # the lit walls (natural log). On 900 rendered visits (3 seeds, one set with real CCTV wall
  # texture) any value from 0.2 to 0.35 found the same exits; 0.15 parts 8 more merged pairs
  # of rendered KY4 but places sim-hard's exits worse at the map (docs/exits_large.md).
  split_depth: 0.25
  # profile: ... that far below the profile's upper quartile: a pipe's unlit far field, three
  # times darker than the lit walls. In those 900 visits such shallow dips from stains and
  # shading reached at most 1.06, the floors of abutting pipes at least 1.87; two pipes 24°
  # apart at rendered Anytown's 7-pipe junction have floors 1.15-1.27 below (1.4 lost them at
  # 4 of its 7 visits).
  split_darkness: 1.1
  # profile: an exit is placed at the vertex of a parabola fitted to its floor: the part of
  # the dip within this fraction of its depth above the darkest point (0..1); at the floor's
  # middle where the floor is flat (no significant curvature). That is the pipe's dark far
  # end, on its axis whatever the stop's offset; the flanks are skewed by it.
  floor_fraction: 0.2
  # profile: narrowest exit, width at half depth (deg); narrower dips are stains or joints.
  min_width_deg: 5.0
  # profile: tallest exit for its width: how far the darkness reaches above and below the
  # horizon (at half its darkness there, up plus down) over the width at half depth. A round
  # pipe's open end is as tall as wide, an egg-shaped one or one seen obliquely about twice;
  # a dark vertical joint, seam or shadow edge runs the whole height of the panorama.
  max_aspect: 4.0
  # profile: a dip is a mark on the wall (stain, cluster of spots, shadow), not an exit, when
  # it is both less dark on the horizon than this fraction of the entry pipe's open end (0..1;
  # the exit within 30° of the entry heading: the robot came in by that pipe, and its unlit far
  # field is as dark as this visit's lamp, exposure and noise let an open end be; a mark darkens
  # the wall only by its albedo) ...
  # The two values are 1st percentiles over 900 rendered visits (benchmarks/exit_cues.py): of
  # 1,767 true exits other than the entry, and of 2,096 whose wall has a dark patch; no true
  # exit there is under both, and any pair from 0.65 to 0.80 and 1.1 to 1.3 made the same
  # decisions. 0 (either key) turns the test off.
  wall_mark_entry_ratio: 0.74
  # profile: ... and less than this many times as dark as the darkest patch of its size on the
  # wall away from the horizon, the exits and full-height stripes (the visit's own marks set
  # the bar).
  wall_mark_contrast: 1.2
  # Exits closer than this are one exit (deg).
  min_separation_deg: 12.0
  # Headings where less than this fraction of the band is valid are not searched (0..1).
  min_valid_fraction: 0.5
  # template: width of the exit template (deg).
  template_width_deg: 30.0
  # template: height of the exit template (deg of elevation).
  template_height_deg: 20.0
  # template: Gaussian blur of the panorama before matching, standard deviation (pixels).
  template_blur_px: 3.0
  # template: smallest NCC (-1..1) of a detected exit.
  template_threshold: 0.4

identify:
  # Identification method: fused (multiple-hypothesis search over every cue) | thesis-ch3
  # (appearance NCC against every known junction, fixed threshold) | thesis-ch4 (exit pattern
  # and IMU reversal check among the neighbours of the previous node).
  method: fused
  # fused: hypotheses kept after each visit.
  beam_width: 8
  # fused: when every hypothesis of a full beam takes a visit for a known junction, the best
  # that takes it for a new one (within prune_log_likelihood) replaces the last that repeats a
  # decision a better one holds: a look-alike closure the whole beam agrees on cannot otherwise
  # be undone by the visits after it (KY4 seed 13 visit 1439 with path_search_m 400: the new
  # junction 10 behind at the visit, +71 over the pass; docs/posegraph.md, "MODEL").
  beam_keeps_new: true
  # fused: a decision is fixed once this many later visits have been seen (visits).
  commit_depth: 16
  # fused: hypotheses scoring this much below the best are dropped (natural log-likelihood).
  prune_log_likelihood: 30.0
  # Standard deviation of an exit heading measured at one visit (deg).
  exit_sigma_deg: 3.0
  # Exits of two visits further apart than this after alignment are different exits (deg).
  exit_match_tolerance_deg: 20.0
  # Log-likelihood of an exit seen at one visit of a node but not at the other (missed or
  # spurious detection); negative.
  exit_miss_log_likelihood: -5.0
  # The same for an exit of a node that no visit saw, known from a drive only (the second
  # pipe of a pair seen as one dip): not seeing it again is what to expect. Negative or 0.
  unseen_exit_miss_log_likelihood: 0.0
  # How widely the exits and the alignment rotation of a different junction spread over
  # heading, for the evidence of a match: log(spread / sigma) - log(sqrt(2 pi)) per matched
  # exit and for the rotation (deg). 360 would treat headings as uniform; pipe networks are
  # laid out along a few directions (streets, 45° and 90° fittings), so a different junction
  # lines up with an observed exit several times more often than that.
  exit_chance_spread_deg: 90.0
  # The exit the robot left by is within this of its travel heading on leaving (deg) ...
  departure_tolerance_deg: 30.0
  # ... and that heading's error, standard deviation (deg): exits closer together than a few
  # of these are both kept as hypotheses.
  departure_sigma_deg: 5.0
  # Log prior of a second pipe hidden beside a mapped exit (two pipes a few degrees apart seen
  # as one exit; near-duplicate junctions: a triangle with one short side), tried only when
  # nothing else explains a visit well; negative. -15, as hidden_pipe_wide_log_prior: -8 lost
  # rendered KY4, -20 kept the hypothesis from living until later visits decide
  # (docs/posegraph.md, "Near-duplicate junctions").
  hidden_pipe_log_prior: -15.0
  # That hypothesis is tried when the best explanation of a visit scores below this
  # (log-likelihood ratio against a new node); lower is faster. 3: a near-duplicate's neighbour,
  # alike in exits and position, scores 0 to 3 for it (length or appearance against).
  hidden_pipe_trigger: 3.0
  # Log prior of a loop closure arriving by a second pipe hidden beside an exit already tied
  # to another pipe (two pipes 20-30° apart seen as one exit at every visit so far); at or
  # below violation_log_likelihood such an arrival is a violation, as before. Negative.
  merged_arrival_log_prior: -6.0
  # A departure by a second pipe hidden beside the mapped exit left by is tried whatever the
  # other candidates score when that exit's dip at the previous visit was at least this wide
  # (deg, at half depth; 51 is the 90th percentile of single mouths on rendered KY4, a dip
  # wider holds a pair about 7x more often; docs/exits_large.md) ...
  hidden_pipe_wide_deg: 51.0
  # ... with this log prior instead of hidden_pipe_log_prior (negative; docs/exits_large.md).
  hidden_pipe_wide_log_prior: -15.0
  # Path length at each end of a drive over which the leave / arrive heading is averaged (m).
  leave_window_m: 0.3
  # Standard deviation of the rotation between two visits of one junction once the drift
  # estimate is applied, excluding drift since the earlier visit (deg).
  heading_sigma_deg: 3.0
  # Prior standard deviation of the IMU's heading drift rate (deg/s); revisits estimate the
  # rate and the estimate is corrected for continuously.
  drift_rate_deg_per_s: 0.02
  # Random-walk part of the drift, which no rate estimate removes (deg/sqrt(s)).
  drift_walk_deg_per_sqrt_s: 0.05
  # How fast the drift rate itself may wander, as a random walk (deg/s per sqrt(s)): the rate
  # estimate's variance grows by its square each second, so it keeps following revisits over
  # a long mission; 0 treats the rate as constant. Off by default: 1e-4 helps the one rendered
  # KY4 it was chosen on (98.4 -> 99.2 % of visits) but not held-out observation seeds 5-7
  # (6,296 -> 6,290 visits right), and costs exit headings at the map (Net3 1.12 -> 1.48 deg).
  drift_rate_walk_deg_per_s_sqrt_s: 0.0
  # Standard deviation of a dead-reckoned position right after a visit (m).
  position_sigma_m: 0.3
  # Growth of that standard deviation per metre of map path between the robot and the node
  # (or of path driven since the node's last visit, where that is shorter) (m/m).
  position_sigma_per_m: 0.03
  # The map path to candidate nodes is searched up to this length (m). Where it stops short, the
  # position evidence falls back on the path driven since the node's last visit (kilometres on
  # KY4: 4.1 and 9.6 km for map paths of 342 and 329 m, sigma 123 and 290 m against 10): 400
  # finds the map paths of KY4's long loops (200 left seeds 0 and 3 a revisit each taken for a
  # new junction; 1,000 maps seeds 0-4 as 400 does; docs/posegraph.md, "MODEL").
  path_search_m: 400.0
  # Length counted for a pipe of unknown length in that search (m); it sets how far the
  # position uncertainty grows along such a pipe (formerly nominal_pipe_m).
  path_search_unknown_length_m: 4.0
  # Spread of where a new junction may lie around the dead-reckoned position (m); sets the
  # position evidence of a known node against a new one.
  new_node_spread_m: 3.0
  # Known nodes are searched within this radius of the dead-reckoned position (m).
  search_radius_m: 12.0
  # Cell size of the spatial grid of node positions (m).
  grid_cell_m: 4.0
  # At most this many known nodes (nearest first) are scored per hypothesis and visit.
  max_candidates: 6
  # Position gate: a known node is a candidate only within this many standard deviations of
  # the position model (position_sigma_m + position_sigma_per_m * reach, reach as the position
  # evidence's: the shorter of the map path and the path driven since the node's last visit),
  # so narrower where the robot is well localised; 0 = the fixed search_radius_m alone.
  # 3 and 4 map rendered KY4 alike; 3 scores fewer candidates (docs/posegraph.md).
  search_gate_sigmas: 3.0
  # A visit reached by an unmapped pipe that no candidate explains (see search_wide_trigger)
  # may close a long loop whose drift put the node beyond search_radius_m: known nodes out to
  # this radius (m) that the gate admits are scored too (the best hypothesis only); at most
  # search_radius_m: never. docs/posegraph.md, "Long loops".
  search_radius_max_m: 40.0
  # ... when the best candidate's log-likelihood ratio against a new node is under this.
  search_wide_trigger: 3.0
  # ... at most this many of them (the ones the robot is most lost against first).
  search_wide_candidates: 6
  # Standard deviation of a driven distance against a mapped pipe's length: fixed part (m)...
  length_sigma_m: 0.15
  # ... plus this fraction of the length.
  length_sigma_fraction: 0.03
  # Log prior of reaching a known node by an unmapped exit (a loop closure) against a new node.
  loop_closure_log_prior: -1.5
  # Log-likelihood of an inconsistent map (a mapped exit leading elsewhere, arriving by an
  # exit tied to another pipe); negative, large.
  violation_log_likelihood: -60.0
  # Appearance: similarity (masked circular NCC, -1..1) of two visits of one junction, mean...
  appearance_same_mean: 0.6
  # ... and standard deviation.
  appearance_same_sigma: 0.15
  # Similarity of two different junctions, mean ...
  appearance_different_mean: 0.25
  # ... and standard deviation.
  appearance_different_sigma: 0.12
  # Calibrate the four figures above from the mission itself: identification runs once with
  # them, then measures the similarity of the revisits it found and of each visit against
  # other junctions of its exit count, and runs again with the medians and spreads measured
  # (lighting, texture and stop offsets make them differ from mission to mission; fused only).
  appearance_calibration: true
  # fused, with an IMU: identify a second time with every heading turned by the drift
  # estimated over all the first pass's revisits at once (the online estimate lags early in
  # a long mission; docs/posegraph.md).
  reheading: true
  # ... only when the drift the first pass left exceeds this at some visit (deg; half of
  # heading_sigma_deg): below it a second smoothing only adds its own error.
  reheading_min_deg: 1.5
  # Passes over turned headings, at most: each pass after the first re-estimates the drift
  # from the loops the pass before closed (and stops when it leaves under reheading_min_deg).
  reheading_passes: 2
  # Fewest revisits (and twice as many different-junction pairs) the calibration needs.
  appearance_calibration_min_samples: 10
  # Smallest standard deviation the calibration may set.
  appearance_sigma_min: 0.05
  # The appearance log-likelihood ratio is clipped to +- this (look-alikes must not decide
  # alone).
  appearance_cap: 4.0
  # Latest visits of a node its appearance is compared with.
  appearance_references: 3
  # Standard deviation of the rotation given by appearance when there is no IMU (deg).
  appearance_rotation_sigma_deg: 3.0
  # Appearance descriptor: panorama resampled to this many pixels per degree.
  appearance_px_per_deg: 1.0
  # Appearance descriptor: rows (elevations) kept around the horizon.
  appearance_rows: 48
  # Appearance descriptor: band-pass, the large-scale shading removed below this scale (deg).
  appearance_highpass_deg: 10.0
  # Without an IMU, assume the robot left by the right-most unexplored exit (the thesis rule)
  # to orient new junctions; an optional prior, never used when an IMU is present.
  rightmost_prior_without_imu: true
  # Pose graph: when a loop closes, re-solve the positions of the nodes nearest it (pipes'
  # dead-reckoned displacements as constraints, least squares), so the next candidates are
  # judged against corrected positions (docs/posegraph.md).
  posegraph: true
  # The most nodes one loop-closure correction moves (nearest the closure by map path; those
  # beyond are held fixed): bounds its cost whatever the map's size.
  posegraph_max_nodes: 200
  # Only hypotheses within this of the best at the visit correct the loop they close (natural
  # log-likelihood); those further behind rarely recover, and corrections are the cost.
  posegraph_log_likelihood: 5.0
  # fused: a decision whose rival (a hypothesis deciding that visit otherwise) scores within
  # defer_log_likelihood of the best stays open past commit_depth, up to this many later
  # visits, so that the route's return can overturn it (commit_depth or less: never deferred).
  defer_depth: 48
  # ... and that margin (natural log-likelihood).
  defer_log_likelihood: 8.0
  # fused: revise committed decisions with later visits (identify/revise.py): a close call's
  # commit waits revise_window visits, then the search is replayed from before it with the
  # rival forced, and the replay kept if it scores higher then (false: the behaviour of 0.4.0;
  # about 10 % more identification time on long missions, docs/posegraph.md, REV).
  revise: true
  # Visits a close call's commit is held for, and its replay covers (visits; more than
  # commit_depth, at most 128: the held visits' hypotheses are all kept).
  revise_window: 32
  # A close call: a hypothesis of the beam explains the visit otherwise, within this of the
  # best at the visit (natural log-likelihood).
  revise_gap_log_likelihood: 8.0
  # Rivals of one close call replayed (the best first), each a replay of revise_window visits.
  revise_rivals: 2
  # Replayed only when a later visit of the window is explained worse than a new junction by
  # this much (natural log-likelihood): the route contradicting the decision.
  revise_symptom_log_likelihood: 3.0
  # A replay is kept when it scores this much above the original at the window's end.
  revise_margin_log_likelihood: 5.0
  # A replay is given up once it trails the original by this much at the same visit.
  revise_abort_log_likelihood: 12.0
  # The most replays, per 100 visits of the mission so far (plus one; 0: no replay): bounds
  # the cost.
  revise_replays_per_100_visits: 2.0
  # With revise (none with it off): the most reruns of a mission's last pass (identify/rerun.py),
  # each the whole pass again with one close call that a later contradiction names forced to a
  # new junction, kept if it scores revise_margin_log_likelihood above the best so far (the pass,
  # or a rerun kept before it, whose turned calls later reruns keep; 0: none). Each costs one
  # pass, and runs only where a contradiction names a call (docs/posegraph.md, MODEL2).
  revise_reruns: 2
  # A close call for the reruns: a known junction chosen by less than this above a new one
  # (natural log-likelihood).
  revise_rerun_gap_log_likelihood: 4.0
  # Method thesis-ch3 only (its keys were identify.thesis_*, still read with a warning).
  thesis_ch3:
    # Similarity above which a visit is a known junction (the thesis's 0.36).
    ncc_threshold: 0.36
  # Method thesis-ch4 only.
  thesis_ch4:
    # Largest exit heading difference of a matching neighbour (deg).
    exit_tolerance_deg: 10.0
    # Largest |IMU now - (IMU neighbour->previous + 180)| (deg).
    imu_tolerance_deg: 20.0

map:
  # Exits judged at the map (docs/mission-format.md section 4, pipetopo/mapping/map_exits.py).
  # An exit no pipe was driven through is listed in unexplored_exits (and, see explored, counts
  # as an exit of its node) when its confidence, the mean detection confidence over the node's
  # visits (0 at visits that did not detect it), is at least this; below, it is a wall mark
  # (0..1; chosen on tune seeds, docs/benchmarks.md "Exits judged at the map").
  exit_min_confidence: 0.8
  # Whether the mission drove every pipe it could: all (an exit no pipe was driven through is
  # not counted, however confident; it is still listed in unexplored_exits), partial (counted
  # when confident enough), auto (all when the mission ends at the node it started from, as an
  # exploring route does, else partial).
  explored: auto
  # A pipe driven through a node goes through the nearest detected exit within this of the
  # heading it was driven at (deg); an undriven detection within this of a driven exit is the
  # merged image of pipes already counted, not an exit of its own.
  pipe_exit_tolerance_deg: 20.0
  # Pipes driven through one detected exit at headings at least this far apart are two exits
  # (a merged pipe pair, seen as one dark dip); closer, the same pipe (deg).
  split_min_separation_deg: 10.0
  # Length drawn for a pipe of unknown length (a mission without odometry) when the map is
  # embedded (m); the drawing's scale only (formerly nominal_length_m).
  embed_unknown_length_m: 1.0
  # map.png: width and height (inches).
  plot_size_in: 8.0
  # map.png: resolution (dots per inch).
  plot_dpi: 100

simulate:
  # The simulator (`pipetopo simulate`): a robot driving a layout, with configurable errors.
  # Free text written as mission.yaml's robot.
  robot: simulated-crawler
  camera:
    # Image width (pixels, 16 to 20000 as mission.yaml).
    width: 320
    # Image height (pixels, 16 to 20000 as mission.yaml).
    height: 240
    # Pinhole horizontal field of view (deg, 3 to 170 as mission.yaml).
    hfov_deg: 90.0
    # Fraction of image rows, from the bottom, hidden by the robot body (0 to 0.8, as mission.yaml).
    occluded_bottom: 0.15
    # OpenCV lens distortion k1 k2 p1 p2 k3 (all zero = pinhole).
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  capture:
    # Nominal camera turn between consecutive images (deg, + = counter-clockwise; 0.5 to 180 either way).
    yaw_step_deg: 30.0
    # Images per visit (2 to 720): they must turn under 360° with the usual step under hfov_deg.
    images: 12
    # Optical centre's distance in front of the camera's turning axis (m, 0 to 1).
    axis_offset_m: 0.03
    # Time per image: the camera step and the exposure (s, > 0).
    image_time_s: 0.5
    # Still time between arriving at a junction and its first image (s, > 0).
    settle_time_s: 1.0
    # Log each image's measured pan in frames.csv (pan_deg); false = nominal i * yaw_step_deg.
    log_pan: true
  motion:
    # Driving speed along a pipe (m/s).
    drive_speed_m_s: 0.2
    # Turning rate of the body in place at a junction (deg/s).
    turn_rate_deg_s: 45.0
  errors:
    # Stop position: uniformly within this distance of the junction centre (m; 0 = centred).
    off_centre_m: 0.03
    # Body heading error at each stop, standard deviation (deg).
    arrival_heading_deg: 2.0
    # Error of each camera step against yaw_step_deg, standard deviation (deg).
    pan_step_deg: 0.3
    # Error of a logged pan against the true pan, standard deviation (deg).
    pan_log_deg: 0.05
    # Gyro bias, drawn once per mission: standard deviation (deg/s); the heading drifts by it.
    imu_bias_deg_s: 0.002
    # Angle random walk of the integrated heading (deg per sqrt(s)).
    imu_random_walk_deg_sqrt_s: 0.01
    # White noise on each logged heading sample, standard deviation (deg).
    imu_noise_deg: 0.05
    # Wheel odometry scale error, drawn once per mission: standard deviation (fraction).
    odometry_scale: 0.01
    # Odometry random-walk noise: standard deviation per sqrt(metre driven) (m).
    odometry_noise_m_sqrt_m: 0.005
    # Time-of-flight range noise, standard deviation (m).
    range_noise_m: 0.005
    # Bursts that break their capture pattern (0 = never). Every n-th visit (the n-th, 2n-th,
    # ...) drops one frame, drawn among images 1 to images - 1: it is not written, its time
    # leaves a gap of two steps.
    drop_frame_every: 0
    # Every n-th visit's servo stalls for one step at an image drawn among 1 to images - 1: that
    # view is taken twice and every later image is one step short (the burst falls short of
    # 360°). A visit may have both faults.
    repeat_frame_every: 0
  logs:
    # imu.csv variant: yaw_rad (integrated heading), quaternion (qw,qx,qy,qz) or gyro_z (rate).
    imu: yaw_rad
    # Sample rate of imu.csv (Hz).
    imu_rate_hz: 20.0
    # Sample rate of odometry.csv (Hz).
    odometry_rate_hz: 10.0
    # Sample rate of range.csv (Hz).
    range_rate_hz: 5.0
    # Farthest time-of-flight return (m); beyond, the cell is empty (no return).
    range_max_m: 4.0
  route:
    # right-most: the thesis rule (take the right-most unexplored branch, turn back at a dead
    # end or a known junction, return to the entry); random: joystick-like driving that still
    # covers every pipe and returns to the entry.
    rule: right-most
    # random: chance of taking an unexplored exit when the node has one (0..1).
    unexplored_bias: 0.8
  scene:
    # Wall materials drawn per junction (concrete, clay, brick).
    materials: [concrete, clay, brick]
    # Nodes of at least this many exits are drawn as manhole chambers (0 = only kind manhole).
    manhole_min_exits: 0
    # Manhole chamber radius (m).
    chamber_radius_m: 0.5
    # Deposits at the invert: depth drawn per junction up to this fraction of the diameter.
    sediment_max: 0.08
    # Pipe joint spacings drawn per junction (m; 0 = no joints).
    joint_spacing_m: [0.0, 1.0, 2.0]
    # Fraction of junctions sharing their exit pattern with an earlier one that also share its
    # material, sediment and joints, so only the texture tells them apart (0..1).
    lookalike_fraction: 0.5
  random_layout:
    # Range of the lengths of the tree's pipes (m); loop-closing pipes up to 1.5x the longest.
    pipe_length_m: [2.0, 5.0]
    # Diameter of every pipe (m).
    diameter_m: 0.2
    # Smallest angle between two exits of one node (deg, at most 45).
    min_angle_deg: 40.0
    # Smallest distance between a pipe and a node or pipe it does not meet (m).
    clearance_m: 1.0
  output:
    # Image files: png (lossless) or jpeg. render.jpeg_quality simulates the camera's own
    # compression in the pixels; this is only how the files are stored.
    image_format: png
    # JPEG quality of stored images, 1..100 (image_format jpeg only).
    jpeg_quality: 90

evaluate:
  # `pipetopo evaluate`: registering a map to a surveyed layout and scoring it.
  # A map node matches a layout node only within this distance after registration (m) ...
  gate_m: 1.0
  # ... or this fraction of the layout's median pipe length, whichever is larger.
  gate_pipe_fraction: 0.3
  # Registration hypotheses pair two nodes only when every exit lines up within this (deg).
  heading_gate_deg: 25.0
  # Map nodes (most exits first) whose pairings with layout nodes seed the hypotheses.
  anchors: 4
  # Map nodes that score every hypothesis before refinement (an evenly spread subset).
  quick_sample: 200
  # Best hypotheses refined by least squares and an optimal assignment.
  refine_top: 12
  # Rounds of assignment + least-squares fit per refined hypothesis.
  refine_iterations: 4
  # Ambiguous when the best clearly different registration scores at least this fraction of the best.
  ambiguity_ratio: 0.9
  # A map pipe may pass this many layout nodes the robot did not stop at (they count as missing).
  path_max_interior: 3
  # ... when the layout path's length is within this fraction of the map pipe's.
  path_length_tolerance: 0.3
  # Graph edit distance only for maps and covered layouts of at most this many nodes (0: never).
  ged_max_nodes: 12
  # Time limit of the graph edit distance (s); the report says when it ran out.
  ged_timeout_s: 2.0
