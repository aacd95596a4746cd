replace LeiteGains::validate -> Result<\(\)> with Ok
replace / with [%*] in pitch_task
replace \+ with - in pitch_task
replace kinematic_lyapunov -> f64 with
replace / with % in kinematic_lyapunov
algorithms.rs:538:21: replace \+ with \* in regressor$
replace WangLiuModel::validate -> Result<\(\)> with Ok
:411:47: replace > with >= in WangLiuModel::validate
:412:50: replace >= with < in WangLiuModel::validate
:413:47: replace != with == in WangLiuModel::validate
:86[56]:43: replace \* with [+/] in WangLiu::step$
:866:47: replace \+ with [-*] in WangLiu::step$
:870:35: replace -= with \+= in WangLiu::step$
:878:48: replace \|\| with && in WangLiu::step$
:48:.*in normalize_m$
in joint_sliding$|replace joint_sliding
:407:26: replace \+ with [-*] in image_feedback_torque
:437:.* in dynamics_parameter_rate$
:461:(15: replace \+= with -=|35: replace \+ with \*|40: replace \* with \+)
:453:22: replace \* with \+ in lyapunov_v
