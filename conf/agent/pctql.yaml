# pCTQL: the RL policy with probability beta = 1 - omega / (1 - eps_c), the tutor otherwise
name: pctql
eps_rl: 0.03
