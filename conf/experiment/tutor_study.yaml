# @package _global_
# How good must a tutor be? Four tutors x {QL, CTQL, pCTQL omega = 0.01, 0.05} x both integrators, distance
# reward, the paper's sizes (S = 10, E = 10000, N = 400). QL ignores the tutor and CTQL omega: the store
# computes each distinct set-up once (26 of the 48 jobs), the others print "stored".
#   python -m ctrl_exp -m experiment=tutor_study results_dir=outputs/store/tutor_study
#   python -m ctrl_exp.report results_dir=outputs/store/tutor_study name=tutor_study
# tutors: paper (linear K, cannot swing up with Gym's integrator), energy (energy-shaping swing-up),
# energy_wrong_model (the same, believing l 30% longer), near_top (linear K near the top, nothing elsewhere).
hydra:
  sweeper:
    params:
      agent: ql,ctql,pctql
      omega: 0.01,0.05
      tutor: paper,energy,energy_wrong_model,near_top
      env.integrator: semi_implicit,euler
