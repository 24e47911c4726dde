# oi_delta_jp: jp with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - jp
  - _self_
name: oi_delta_jp
integrator: one_step
c: 2.5                      # the offset q_d - q realises dq ~ (K/D) (q_d - q) under the JIC: c = velocity_fraction (D/K) / dt = 0.5 * 0.083 * 60 makes joints 1-4 reach jv's velocity bound
tilt_correction: keep_hand_velocity  # jp's bound at 30 degrees, corrected without moving the hand: push seed 0 62% (no bound) -> 88%
                                     # (least_change) -> 94%, reach 96/85/96% -> 93/96/93% -> 100/96/96% (docs/action_spaces.md, "Tilt bound")
