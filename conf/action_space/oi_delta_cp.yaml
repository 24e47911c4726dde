# oi_delta_cp: cp with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - cp
  - _self_
name: oi_delta_cp
integrator: one_step
c: 6.0                      # the offset x_d - x realises the twist K_p (x_d - x): c = velocity_fraction / (pose_gain dt) = 0.5 * 60 / 5 reaches cp's velocity bound
