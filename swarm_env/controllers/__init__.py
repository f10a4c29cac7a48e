"""Controllers that know the physics: reference policies, not learners.

- :mod:`swarm_env.controllers.deployments`: the paper's fixed formations (random, LAA, PAA, CAA).
- :mod:`swarm_env.controllers.strong`: null-steering deployments (the end-fire binomial line, compact
  formations with per-slot optimal weights).
- :mod:`swarm_env.controllers.causal`: :class:`CausalController`, the ceiling without an oracle.
- :mod:`swarm_env.controllers.targeting`: the model they plan with (one eavesdropper, no errors) and
  which eavesdropper they null when there are several.
- :mod:`swarm_env.controllers.optimizer`: :class:`PerStepOptimizer`, the per-slot oracle ceiling
  (it reads the eavesdropper's next position), planning on the torch twin
  :mod:`swarm_env.torch_physics`.

They read the env's physical state (``joint_state()``), which no learner observes.
Import the submodules directly; this package does not import torch.
"""
