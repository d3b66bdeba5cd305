"""The keys of the files the commands write, documented once.

``summary.json`` (``diagrams.run_scenario.summarize``) is a contract like the
scenario keys: keys may be added, never renamed. ``monte_carlo.json``
(``diagrams.monte_carlo``) and ``comparison.json`` (``diagrams.compare``) hold
summaries and metrics of many runs. The outputs reference of the
documentation (docs/reference/outputs.md) is generated from these tables, and
a test runs every shipped scenario and finds each key of its summary here.

A key is written as its path in the JSON: ``collision.time``, ``[]`` for the
items of a list, ``*`` for a key that is a name (a law, a scenario).
"""

SUMMARY_KEYS = {
    "controller": "The law that ran (`controller.law`, or `--controller`).",
    "duration": "The simulated time reached [s]: `simulation.duration`, or the "
    "time of the exit from F.",
    "collided": "Whether the run left F (the end effector, a guarded collision "
    "sphere, or a joint at a limit).",
    "collision": "null, or the exit from F: `{time, obstacle, position, cause}`, "
    "with `sphere` in scenarios with shapes or spheres and `joint`, `limit` at a "
    "joint limit.",
    "collision.time": "The time of the exit [s], found by the free-space "
    "monitor's witness function.",
    "collision.obstacle": '`"boundary"`, the 0-based index into '
    '`workspace.obstacles`, or `"joint_limit"` (an exit at a joint limit, '
    "`arm.joint_limits: true`).",
    "collision.position": "Where it happened [m, d coordinates]: the end "
    "effector's position, or the collision sphere's centre when `sphere` names "
    "one (at a joint limit, the end effector's).",
    "collision.cause": "Why the run left F: `law` (the naive or quadratic law, "
    "no guarantee), `qp_infeasible` (the `cbf_qp` law after an infeasible QP), "
    "`actuator_saturation` (the commanded torque exceeded the URDF's effort "
    "limit before the exit), `sampling` (a zero-order hold), `velocity_filter` "
    "(a velocity filter but no hold), `integration` (none of the above: the "
    "integrator's error). See the scenario files page.",
    "collision.sphere": "Scenarios with shapes or spheres only: the collision "
    "sphere's 0-based index into `arm.collision_spheres`, or `end_effector`.",
    "collision.joint": "At a joint limit: the joint's name.",
    "collision.limit": "At a joint limit: `lower` or `upper`.",
    "min_clearance": "The end effector's least Euclidean distance over the run "
    "[m], in d dimensions, negative inside: to the wall and to each obstacle "
    "(with shapes or spheres, to each surface).",
    "min_clearance.boundary": "To the wall [m].",
    "min_clearance.obstacles": "To each obstacle, in the order of "
    "`workspace.obstacles` [m].",
    "max_navigation_value": "The largest kU over the run.",
    "max_g": "The largest g over the run (the proof keeps g < k).",
    "final_tracking_error": "||q - phi(r)|| at the end [rad, or m for prismatic "
    "joints].",
    "speed_last_5s": "`{mean, min, max}` of the speed over the last 5 s of "
    "simulated time: ||xdot|| [m/s] for `speed_law: task`, ||qdot|| for "
    "`joint`.",
    "speed_last_5s.mean": "The time average (trapezoidal rule).",
    "speed_last_5s.min": "The least speed.",
    "speed_last_5s.max": "The largest speed.",
    "max_abs_torque": "Per joint, the largest |u_j| commanded [N m, or N], "
    "gravity compensation included.",
    "path_rate_ratio_final": "rdot / v(r) at the end (null when v = 0).",
    "wall_time_s": "The run's wall time [s].",
    "actuator_saturated": "Whether the commanded torque exceeded the model's "
    "effort limits, which `MultibodyPlant` enforces by clipping "
    "(`max_abs_torque` is the commanded torque).",
    "qp": "null except for the `cbf_qp` law: the QP solves of the run.",
    "qp.solves": "The QPs solved.",
    "qp.infeasible": "Those that were infeasible.",
    "qp.first_infeasible_time": "The time of the first infeasible QP [s] (null "
    "if none).",
    "qp.mean_solve_us": "The mean wall time of one solve [us].",
    "qp.max_solve_us": "The largest wall time of one solve [us].",
    "qp.osqp_solves": "How many solves needed OSQP (the reference solver).",
    "qp.mean_osqp_solve_us": "The mean wall time of one OSQP solve [us].",
    "qp.max_iterations": "The most OSQP iterations of one solve.",
    "qp.fallback_solves": "How many least-violation problems Clarabel solved "
    "after OSQP reached its iteration limit on them.",
    "min_clearance_spheres": "A list in the order of `arm.collision_spheres` "
    "(empty without spheres), guarded or only measured.",
    "min_clearance_spheres[].frame": "The sphere's frame.",
    "min_clearance_spheres[].radius": "Its radius r_j [m].",
    "min_clearance_spheres[].boundary": "The least distance inside the wall "
    "minus r_j [m] where the wall applies, else null.",
    "min_clearance_spheres[].obstacles": "For each obstacle, the least "
    "||p_j - c_i|| - rho_i - r_j over the run, Euclidean to its surface [m].",
    "min_signed_distance_links": "SceneGraph's least signed distance between "
    "the model's collision geometry and the obstacles over the run [m], null "
    "without such geometry.",
    "lambda": "The lambda used, resolved when the scenario states it otherwise "
    "(`potential_width`, `start_potential`).",
    "min_joint_limit_margin": "One entry per position of q: the least "
    "min(q_i - qmin_i, qmax_i - q_i) over the run [rad or m], null for a joint "
    "without both limits.",
    "lead_in": "null without `path.lead_in` or when q(0) is on the path; else "
    "the lead-in that ran.",
    "lead_in.length": "Its length in joint space [rad].",
    "lead_in.duration": "Its duration at the assigned rate [s].",
    "lead_in.planner": "`straight` or `RRTConnect`.",
    "lead_in.waypoints": "The route, q(0) first.",
    "lead_in.r_start": "r(0), where the lead-in's parameter starts.",
    "lead_in.r_join": "The path parameter where it joins the path.",
    "lead_in.speed": "Its joint-space speed [rad/s].",
    "lead_in.min_clearance": "The least clearance checked along it (null where "
    "it does not apply).",
    "lead_in.min_joint_limit_margin": "The least joint-limit margin checked "
    "along it (null where it does not apply).",
    "lead_in.min_self_distance": "The least distance between the links checked "
    "along it (null where it does not apply).",
    "lead_in.planning_time_s": "The planner's wall time [s].",
    "reached_path_after": "The first time [s] after which r >= r_join and "
    "||q - phi(r)|| stays below 1e-3 for the rest of the run; null if never or "
    "on an exit. Without a lead-in it is Monte Carlo's time to converge.",
    "min_self_distance_links": "SceneGraph's least signed distance between two "
    "of the model's own links over the run [m], for the pairs the plant does "
    "not filter; null without such pairs.",
    "stall": "null, or for a run that stayed in F, did not reach its path and "
    "ended at rest (||qdot|| <= 0.01 over its last second), where it stopped.",
    "stall.time": "The end of the run [s].",
    "stall.q": "q there.",
    "stall.tracking_error": "||q - phi(r)|| there.",
    "stall.navigation_value": "kU there.",
    "stall.gradient_norm": "||d(kU)/dq|| there, null under `cbf_qp`.",
    "stall.case": "`plateau` (k - kU <= 0.01 k: U flat near 1, r held still by "
    "(34)), `spurious_minimum` (below that, ||d(kU)/dq|| <= 0.01: a critical "
    "point other than the target) or `other`.",
    "chain_model": "true when the controller took its terms from the compiled "
    "chain model, false for the plant's calls (`implementation.chain_model`).",
}
"""summary.json, written by ``python -m diagrams.run_scenario`` (and in
``out/paper_experiment/``) for each run."""

MONTE_CARLO_KEYS = {
    "scenario": "The scenario the samples ran, as plain data with its YAML keys.",
    "seed": "The random seed of the draws (`--seed`).",
    "samples": "One entry per start, in the order drawn.",
    "samples[].index": "The start's 0-based index.",
    "samples[].initial_end_effector": "x(0) [m], d coordinates.",
    "samples[].initial_joints": "q(0), for a model with more joints than task "
    "coordinates (drawn within the joint limits); absent otherwise.",
    "samples[].elbow": "The two-joint arm's elbow branch drawn, else null.",
    "samples[].*": "Per law (`proposed`, `naive`, and `end_effector_only` with "
    "`--end-effector-only`): the run's summary.json, with the keys below; or, "
    "for a start that failed, `failed` (or `no_lead_in`) with the message.",
    "samples[].*.time_to_converge": "The time [s] after which ||q - phi(r)|| "
    "stays below 1e-3 rad to the end of the run (with a lead-in, "
    "`reached_path_after`); null if never.",
    "samples[].*.r0": "r(0) used.",
    "samples[].*.initial_tracking_error": "||q(0) - phi(r(0))||, the start's "
    "distance from the path.",
    "samples[].*.initial_navigation_value": "kU(0).",
    "samples[].*.failed": "A start whose simulation failed: the message.",
    "samples[].*.no_lead_in": "A start with no lead-in: the message.",
    "totals": "Per law, counts over the samples.",
    "totals.*": "One law's counts.",
    "totals.*.samples": "The samples.",
    "totals.*.collisions": "Runs that left F (every exit).",
    "totals.*.end_effector_exits": "Exits of the end effector through the wall "
    "or an obstacle.",
    "totals.*.sphere_exits": "Exits of a collision sphere.",
    "totals.*.joint_limit_exits": "Exits at a joint limit.",
    "totals.*.converged": "Runs with a time to converge.",
    "totals.*.failed": "Runs whose simulation failed.",
    "totals.*.no_lead_in": "Starts with no lead-in.",
    "totals.*.link_collisions_spheres": "Runs in which a collision sphere came "
    "within 0 of an obstacle or the wall where it applies (guarded or only "
    "measured); null without spheres.",
    "totals.*.link_collisions_scene": "Runs in which SceneGraph's signed "
    "distance between the model's collision geometry and the obstacles went "
    "below 0; null without such geometry.",
    "rejected_draws": "The draws rejected, by reason.",
    "rejected_draws.*": "How many draws were rejected for each reason: "
    "`outside_F`, `singular`, `ik_failed` (inverse kinematics failed), "
    "`joint_limits` (a model drawn in joint space), `spheres_not_clear` (a "
    "collision sphere not clear of the obstacles), `self_collision` (with a "
    "lead-in, two links closer than 1 mm).",
}
"""monte_carlo.json, written by ``python -m diagrams.monte_carlo``; the
finished runs go to ``monte_carlo.partial.jsonl`` until it is written."""

COMPARISON_KEYS = {
    "command": "The command line that wrote the file.",
    "settings": "The comparison's settings.",
    "settings.laws": "The laws compared (each alpha of the `cbf_qp` law is one).",
    "settings.alphas": "`--alphas`.",
    "settings.torque_limit": "`--torque-limit`, or null.",
    "settings.samples": "`--samples`, the Monte Carlo starts.",
    "settings.seed": "`--seed`.",
    "settings.r0_study": "`--r0-study`.",
    "settings.cbf_qp_available": "Whether the `cbf_qp` law ran.",
    "settings.converged_error": "The tracking error [rad] below which a run "
    "counts as converged.",
    "settings.note": "Present when the `cbf_qp` law is not available.",
    "definitions": "How each metric is computed, as text (the metrics below).",
    "scenarios": "Per scenario name, the results.",
    "scenarios.*": "One scenario's results, by its name (the file's stem).",
    "scenarios.*.figures.*": "One figure's file, in the output folder.",
    "scenarios.*.scenario": "The scenario, as plain data with its YAML keys.",
    "scenarios.*.runs": "Per law, the metrics of the run as given.",
    "scenarios.*.best_alpha": "Per metric, which alphas are best "
    "(`{alphas, value}`, ties all listed).",
    "scenarios.*.figures": "The figure files written, by figure.",
    "scenarios.*.r0_study": "With `--r0-study`: `starts`, `totals`, `best_alpha`.",
    "scenarios.*.monte_carlo": "With `--samples`: `starts`, `totals`, "
    "`best_alpha`, `rejected_draws`.",
    "scenarios.*.runs.*": "One law's run as given: the metrics of "
    "`definitions` and those of the run metrics table below.",
    "scenarios.*.best_alpha.*": "Per metric of the runs as given, which alphas "
    "of the `cbf_qp` law are best.",
    "scenarios.*.best_alpha.*.alphas": "The best alphas, ties all listed.",
    "scenarios.*.best_alpha.*.value": "Their value (null when not finite).",
    "scenarios.*.*.starts": "A study's starts (`r0_study` or `monte_carlo`), in order.",
    "scenarios.*.*.starts[].index": "The start's index in its study.",
    "scenarios.*.*.starts[].initial_end_effector": "A Monte Carlo start's x(0) [m].",
    "scenarios.*.*.starts[].elbow": "A Monte Carlo start's elbow branch.",
    "scenarios.*.*.starts[].r0": "r(0) of the start.",
    "scenarios.*.*.starts[].*": "One law's run from the start: the metrics of "
    "`definitions` and those of the run metrics table below.",
    "scenarios.*.*.totals": "Per law, the study's counts and distributions.",
    "scenarios.*.*.totals.*": "One law's.",
    "scenarios.*.*.totals.*.runs": "The runs.",
    "scenarios.*.*.totals.*.failed": "Runs that failed.",
    "scenarios.*.*.totals.*.no_lead_in": "Starts with no lead-in.",
    "scenarios.*.*.totals.*.collisions": "Runs that left F.",
    "scenarios.*.*.totals.*.converged": "Runs that converged.",
    "scenarios.*.*.totals.*.actuator_saturated": "Runs whose torque exceeded "
    "the model's effort limits.",
    "scenarios.*.*.totals.*.qp_infeasible_runs": "`cbf_qp` runs with an "
    "infeasible QP (null for the other laws).",
    "scenarios.*.*.totals.*.exceeds_torque_limit": "Runs above the torque "
    "limit (null without one).",
    "scenarios.*.*.totals.*.*": "A metric's distribution over the runs "
    "(`distributions` of `definitions`).",
    "scenarios.*.*.totals.*.*.count": "The runs it is over.",
    "scenarios.*.*.totals.*.*.median": "The median.",
    "scenarios.*.*.totals.*.*.q1": "The first quartile.",
    "scenarios.*.*.totals.*.*.q3": "The third quartile.",
    "scenarios.*.*.totals.*.*.worst": "The worst value.",
    "scenarios.*.*.best_alpha": "Per count or statistic of the totals "
    "(`collisions`, `min_clearance median`, ...), which alphas are best.",
    "scenarios.*.*.best_alpha.*": "One count's or statistic's.",
    "scenarios.*.*.best_alpha.*.alphas": "The best alphas, ties all listed.",
    "scenarios.*.*.best_alpha.*.value": "Their value (null when not finite).",
    "scenarios.*.*.rejected_draws": "The Monte Carlo draws rejected, by reason "
    "(as `rejected_draws` of monte_carlo.json).",
    "scenarios.*.*.rejected_draws.*": "How many for one reason.",
    "wall_time_s": "The comparison's wall time [s].",
}
"""comparison.json, written by ``python -m diagrams.compare``, with
``comparison.md`` (its tables); the metrics of each run are defined in
``diagrams.compare.DEFINITIONS``, which the file also holds."""

COMPARISON_RUN_KEYS = {
    "collision": "The run's `collision` (summary.json).",
    "duration": "The simulated time reached [s].",
    "final_tracking_error": "summary.json's `final_tracking_error`.",
    "actuator_saturated": "summary.json's `actuator_saturated`.",
    "wall_time_s": "The run's wall time [s].",
    "min_clearance_by_circle": "summary.json's `min_clearance`: "
    "`{boundary, obstacles}` [m].",
    "max_abs_torque_by_joint": "Per joint, the largest |u_j| [N m, or N].",
    "max_torque_rate_by_joint": "Per joint, `max_torque_rate`'s value [N m/s].",
    "r0": "r(0) of the run.",
    "failed": "A run that failed: the message.",
    "no_lead_in": "A start with no lead-in: the message.",
}
"""The metrics of one run in comparison.json besides those of
``diagrams.compare.DEFINITIONS``."""
