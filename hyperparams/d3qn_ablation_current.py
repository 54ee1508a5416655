# Ablation (Table 6): no prediction, the paper's baseline: current sectors only, no forecast reward terms.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_ablation_current
from sb3_uam.zoo.config import ablation

hyperparams = ablation("d3qn-baseline")
