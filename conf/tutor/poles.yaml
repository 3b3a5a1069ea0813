# pole placement on the linearised model (docs/model.md#tutor); these poles give the paper's K to 2 decimals
method: poles
poles: [0.975, 0.75]
eps_c: 0.03
action: nearest      # nearest: the grid torque nearest to v(x); continuous: v(x) saturated is applied, its nearest index credited
