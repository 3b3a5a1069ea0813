# @package _global_
# Which modelling choice decides CTQL vs QL on E_t (distance reward, the paper's sizes, S = 20)?
# The baseline (Gym's integrator, the nearest grid torque for the tutor, CTQL's rule max Q > 0, prize 5 within
# 0.05, Q initialised to 0, the paper's angle grid) and each choice flipped one at a time; then a small factorial
# of integrator x tutor action x threshold. QL runs once per configuration it can see (it ignores the tutor's
# switches and CTQL's threshold). The report shows CTQL - QL in E_t per configuration, with intervals.
#   python -m ctrl_exp.report results_dir=outputs/store/ctql_ablation name=ctql_ablation
sessions: 20
grid:
  - {agent: ql}
  - {agent: ctql}
  - {agent: ql, set: ["env.integrator=euler"]}
  - {agent: ctql, set: ["env.integrator=euler"]}
  - {agent: ctql, set: ["tutor.action=continuous"]}
  - {agent: ctql, set: ["agent.state_threshold=0.05"]}
  - {agent: ql, set: ["reward.prize=0"]}
  - {agent: ctql, set: ["reward.prize=0"]}
  - {agent: ql, set: ["reward.prize_radius=0.2"]}
  - {agent: ctql, set: ["reward.prize_radius=0.2"]}
  - {agent: ql, set: ["learning.q_init=1.0"]}
  - {agent: ctql, set: ["learning.q_init=1.0"]}
  - {agent: ql, set: ["discretization.angles=[-3.14159265359,-2.97624567182,-2.81089869005,-2.64555170829,-2.48020472652,-2.31485774475,-2.14951076298,-1.98416378121,-1.81881679945,-1.65346981768,-1.48812283591,-1.32277585414,-1.15742887238,-0.992081890607,-0.826734908839,-0.661387927072,-0.496040945304,-0.330693963536,-0.165346981768,0,0.165346981768,0.330693963536,0.496040945304,0.661387927072,0.826734908839,0.992081890607,1.15742887238,1.32277585414,1.48812283591,1.65346981768,1.81881679945,1.98416378121,2.14951076298,2.31485774475,2.48020472652,2.64555170829,2.81089869005,2.97624567182,3.14159265359]"]}
  - {agent: ctql, set: ["discretization.angles=[-3.14159265359,-2.97624567182,-2.81089869005,-2.64555170829,-2.48020472652,-2.31485774475,-2.14951076298,-1.98416378121,-1.81881679945,-1.65346981768,-1.48812283591,-1.32277585414,-1.15742887238,-0.992081890607,-0.826734908839,-0.661387927072,-0.496040945304,-0.330693963536,-0.165346981768,0,0.165346981768,0.330693963536,0.496040945304,0.661387927072,0.826734908839,0.992081890607,1.15742887238,1.32277585414,1.48812283591,1.65346981768,1.81881679945,1.98416378121,2.14951076298,2.31485774475,2.48020472652,2.64555170829,2.81089869005,2.97624567182,3.14159265359]"]}
  - {agent: ctql, set: ["env.integrator=euler", "tutor.action=continuous"]}
  - {agent: ctql, set: ["env.integrator=euler", "agent.state_threshold=0.05"]}
  - {agent: ctql, set: ["tutor.action=continuous", "agent.state_threshold=0.05"]}
  - {agent: ctql, set: ["env.integrator=euler", "tutor.action=continuous", "agent.state_threshold=0.05"]}
hydra:
  sweeper:
    params:
      cell: range(0,18)
