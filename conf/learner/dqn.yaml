# DQN: an MLP Q-network trained on a replay buffer against a target network (Huber loss, Adam); the discount is
# learning.gamma, the exploration decays linearly from eps_start to agent.eps_rl. Why these values: docs/dqn.md
name: dqn
hidden: [64, 64]       # hidden layer sizes (ReLU)
learning_rate: 0.001   # Adam's step size
buffer: 20000          # replay buffer capacity, in transitions
batch: 64              # transitions per update
train_every: 2         # an update every this many steps
learning_starts: 1000  # the first update after this many steps of the session
target_period: 500     # steps between copies of the network into the target network
eps_start: 1.0         # exploration at the first step
eps_decay: 0.5         # fraction of the session's steps over which it decays to agent.eps_rl
max_grad_norm: 10.0    # gradients clipped to this global norm
huber_delta: 1.0       # the Huber loss's delta
tau: 1.0               # every target_period steps the target network moves this far to the network: 1 copies it, below 1 a soft (Polyak) update
double: false          # Double DQN: the target's action chosen by the network, valued by the target network
