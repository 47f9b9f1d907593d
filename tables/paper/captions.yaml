# The paper's captions of the figures and tables this suite reproduces, verbatim from its
# LaTeX source (citations dropped): {output kind: {experiment name of config/paper.yaml,
# or '*' for any: caption}}. The HTML report (analysis/report.py) shows them beside ours.
learning_curves:
  gym: Learning curves on eight Gym continuous control tasks. The shaded region represents half a standard
    deviation of the average evaluation over 10 trials. Curves are smoothed uniformly for visual clarity.
  pybullet: Learning curves on four PyBullet continuous control tasks. The shaded region represents half
    a standard deviation of the average evaluation over 10 trials. Curves are smoothed uniformly for visual
    clarity.
  dmc: Learning curves on four DMControl continuous control tasks. The shaded region represents half a
    standard deviation of the average evaluation over 10 trials. Curves are smoothed uniformly for visual
    clarity.
  guidance: Comparison of learning curves obtained by using MSE and KL divergence as optimization objectives
    across eight Gym continuous control tasks. The shaded region represents half a standard deviation
    of the average evaluation over 10 trials. Curves are smoothed uniformly for visual clarity.
ablation:
  alpha: Comparison of the average returns obtained by the Q-CVAE model with different Q-guided coefficients
    $\alpha$ on the HalfCheetah and Ant tasks. Curves are smoothed uniformly for visual clarity.
  H: Ablation experiments of our algorithm with different numbers of policy priors $H$ on HalfCheetah
    and Ant tasks. Curves are smoothed uniformly for visual clarity.
  mu: Ablation experiments of our algorithm with different PGC coefficients $\mu$ on HalfCheetah and Ant
    tasks. Curves are smoothed uniformly for visual clarity.
  decay: Ablation experiments of our algorithm with PGC coefficients $\mu = 1.0$, using different exponential
    decay parameters $\text{decay\_rate}$ on the HalfCheetah and Ant tasks. The curves are smoothed uniformly
    for visual clarity.
  noise: Average return over 10 random seeds under varying percentages of reward noise perturbation. Curves
    are smoothed uniformly for visual clarity.
q_values:
  qcvae: Q-value evolution curves for actions sampled from the Q-CVAE and the actor network on the HalfCheetah
    and Ant tasks. The curves are smoothed uniformly for visual clarity.
toy_profile:
  toyenv: Detailed description of the Toy environment and a comparative analysis of the policies learned
    by the EBP and TD3 algorithms.
probability_of_improvement:
  '*': RLiable analysis allowing us to aggregate results across three continuous control environments
    and show the probability of improvement for EBP across our empirical evaluation.
runtime:
  cost: Wall-clock training time and GPU utilization of each algorithm on the HalfCheetah-v3 task, measured
    over 2M environment steps.
results:
  gym: Average performance on the Gym benchmark at 200k, 1M, and 2M timesteps over 10 random seeds. $\pm$
    corresponds to a standard deviation over trials. The highest performance is bolded.
hyperparameters:
  '*': A complete comparison of hyper-parameter choices between EBP, EBP(DDPG) and six baselines, including
    DDPG, TD3, SAC, BAC, ALH, and NNPG.
