# Ablation: plain DQN update (no double-Q target, no dueling network) on the method's fused GLPPM state.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_ablation_dqn
from sb3_uam.zoo.config import ablation

hyperparams = ablation("glppm-fused", double_q=False, dueling=False)
