# jt: joint torque: tau = s(a) + g(q); no feedback loop outside the policy.
defaults:
  - _base
  - _self_
name: jt
base: jt
torque_fraction: 0.5        # torque range as a fraction of Franka's tau_max
