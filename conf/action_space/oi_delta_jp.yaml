# oi_delta_jp: jp with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - jp
  - _self_
name: oi_delta_jp
integrator: one_step
c: 2.5                      # the offset q_d - q realises dq ~ (K/D) (q_d - q) under the JIC: c = velocity_fraction (D/K) / dt = 0.5 * 0.083 * 60 makes joints 1-4 reach jv's velocity bound
max_tilt: null              # no tilt bound, though jp has one: at 30 push seed 0 rose from 62% to 88%, but reach fell to 93/96/93%
                            # (median below 95%), its corrections turning shoulder and elbow too (docs/action_spaces.md, "Tilt bound")
