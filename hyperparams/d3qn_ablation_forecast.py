# Ablation (Table 6): forecast sectors only (GLPPM), without the current ones.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_ablation_forecast
from sb3_uam.zoo.config import ablation

hyperparams = ablation("glppm-forecast")
