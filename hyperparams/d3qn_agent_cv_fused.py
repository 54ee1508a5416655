# Predictors (Table 5): fused state with the cv forecaster in place of the GLPPM.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_agent_cv_fused
from sb3_uam.zoo.config import ablation

hyperparams = ablation("cv-fused")
