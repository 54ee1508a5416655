# Architectures (Table 4): fused state with the mamba forecaster in place of the GLPPM.
# python -m sb3_uam.train --env UAM-v0 -conf d3qn_agent_mamba_fused
from sb3_uam.zoo.config import ablation

hyperparams = ablation("mamba-fused")
