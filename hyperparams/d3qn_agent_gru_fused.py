# Predictors (Table 5): fused state with the gru forecaster in place of the GLPPM.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_agent_gru_fused
from sb3_uam.zoo.config import ablation

hyperparams = ablation("gru-fused")
