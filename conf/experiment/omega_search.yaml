# @package _global_
# Which omega should pCTQL use? An Optuna search of omega on the pendulum, per integrator and reward, at the paper's
# sizes (S = 10 sessions, E = 10000 episodes, N = 400 steps, 1000 robustness rollouts); docs/search.md.
#   python -m ctrl_exp -m experiment=omega_search   (four searches: both integrators x both rewards)
#   python -m ctrl_exp experiment=omega_search      (one: Gym's integrator, the distance reward)
# Each search: 20 trials of omega in [0.001, 0.2] (log scale), objectives E_t (down) and the robustness goal share
# (up); each set-up of its Pareto front then measured again on 10 fresh sessions.
search:
  trials: 20
  space:
    omega: tag(log, interval(0.001, 0.2))
  objectives: [E_t, goal_share]
  sampler: tpe
  seed: 0
  confirm: 10
hydra:
  sweeper:
    params:
      env.integrator: euler,semi_implicit
      reward: distance,gym
