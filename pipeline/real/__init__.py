"""The "real" robot behind one interface (docs/real_robot.md).

A real-robot backend has the training simulation's backend interface (pipeline/envs/sim.py):
`n_worlds, model, controller_tau, measured(), object_pose(), reset(mask, qpos), step(command) ->
(Ticks, unstable), close()`, so PandaVecEnv, the tasks and the action spaces run on it unchanged.

- `twin` (pipeline/real/twin.py): a MuJoCo world of its own at 1 kHz with Franka's safety layer and
  documented, seeded dynamics errors.
- `log` (pipeline/stages/eval_real.py): trajectories recorded on a physical robot, in the trajectory schema.
- `franka` (pipeline/real/franka.py): a Franka Research 3 driven through franky-control, one world.
"""
