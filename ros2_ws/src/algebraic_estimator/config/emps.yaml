# estimator for a real drive: the EMPS axis (a DC motor on a ball screw, 1 kHz, position in m,
# command in V; the recordings are in the repository's data/emps). Units: m, m/s, V, s. Give it
# to `./scripts/identify ... --params-file` and to the estimator node fed with a converted
# recording (`ros2 run dc_motor_bringup player BAG`):
#   --ros-args --params-file $(ros2 pkg prefix algebraic_estimator)/share/algebraic_estimator/config/emps.yaml
# Only what is a property of this drive; the model error of a real drive is found and handled
# by the defaults (misfit_policy 'auto', docs/derivation.md section 9).
/**:
  ros__parameters:
    sample_time: 0.001       # s, 1 kHz
    # The axis has a constant offset force besides Coulomb friction (the published model's
    # OF, about 15 % of the Coulomb level): theta'' + B theta' + mu sign(theta') + c = A V.
    friction_offset: true
