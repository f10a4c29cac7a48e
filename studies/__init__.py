"""The research log: one script per question, each run by the one command in its docstring (``python
studies/NAME.py --help`` lists its options), each result on the docs page named beside it.  The performance suite
(timings, with their comparisons) is ``python -m benchmarks``; these are the studies that measured what the project
knows about its physics, its controllers and its learners.

=======================  =================================================================  ======================
study                    question                                                           result in
=======================  =================================================================  ======================
calibration              the default scenario: random swarm, 0.5 m lines, the upper bound   docs/parameters.md
optimizer                the oracle per-step optimiser against the analytic bound           docs/training.md
causal                   the causal controller against the bound                            docs/training.md
precision                how precisely must a swarm place its UAVs                          docs/velocity-mode.md
imitation_precision      how precisely can a network imitate the causal controller          docs/velocity-mode.md
action_precision         what precision each action mode keeps                              docs/results.md
ablation                 what each lever of the velocity-mode learner is worth              docs/velocity-mode.md
dagger_levers            the DAgger recipe's levers: demonstrator patterns, spacings        docs/results.md
dagger_settings          flat, centralised-actor and decentralised DAgger                   docs/results.md
apg_finetune             analytic-gradient fine-tuning of the DAgger clone                  docs/results.md
imperfect_swarm          the recipe trained and evaluated under 1 cm of position error      docs/results.md
imperfect_paired         5 mm, 1 cm, 10 degrees: paired episodes and standard errors        docs/experiments.md
placement_headroom       what placement leaves to learn under position errors               docs/experiments.md
imperfect_learner        the error-aware teacher's clone and paired ES under the error      docs/experiments.md
against_causal           trained runs against the causal controller in their own worlds     docs/experiments.md
multi_eve                the recipe on the E-null teacher against E = 1-3 eavesdroppers     docs/experiments.md
mixed_eve                one policy for E = 1-3 eavesdroppers against a policy per E        docs/experiments.md
any_k                    one deep-sets policy for K = 4-32 against a policy per K           docs/performance.md
forming                  learned swarms at K = 16, 32 that form without collisions          docs/performance.md
offline_online           fine-tuning levers from the clone against continued DAgger         docs/results.md
residual_ppo             on-policy PPO on a residual of the clone                           docs/results.md
paired_es                paired evolution strategies on the clone; the return's smoothness  docs/results.md
from_scratch             GDMTD3 with no demonstrator: what each change is worth             docs/results.md
critic_fit               can a critic fit the null offline: an MLP or one pooled over UAVs  docs/results.md
template_search          from scratch with no critic: CEM over formation templates          docs/results.md
searched_chain           the mission's chain (GDMTD3) from a searched teacher, no design    docs/results.md
mission_variant          a variant of the main job's mission on its own base                docs/results.md
slot_planner             planning on the reward model: DAgger through it, refinement        docs/results.md
unseen_seeds             the main job's policies on seeds the project never evaluates on    docs/results.md
gap_to_causal            a trained swarm's gap to the causal controller, term by term       docs/results.md
altitude                 the climb: GDMTD3's critic against the myopic planner's height     docs/results.md
gathering                a teacher that forms in one slot, and the mission's chain on it     docs/results.md
reproducibility          what makes a seeded run differ bit for bit                         docs/reproducibility.md
=======================  =================================================================  ======================
"""
