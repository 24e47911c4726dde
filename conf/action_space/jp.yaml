# jp: joint position: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate.
defaults:
  - _base
  - _self_
name: jp
base: jp
