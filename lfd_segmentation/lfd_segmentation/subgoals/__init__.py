"""Portable subgoal discovery (thesis Ch. 3, Algorithm 3): agent-space subgoals from a salience
function, clustered with an infinite Gaussian mixture (or E-M given K), turned into option
termination sets, and the Light-Chain experiment of Sec. 3.5-3.6 (Figures 3.2, 3.3).

Modules (pure: NumPy/SciPy/numba, scikit-learn for E-M; no rclpy):

- ``igmm``: IGMM collapsed Gibbs sampler, NIW prior, concentration resampling (Sec. 3.2.5);
- ``em``: Gaussian E-M with 10 restarts (Sec. 3.2.4);
- ``options``: the cluster -> termination-set mapping (Mahalanobis balls, Sec. 3.4.1);
- ``lightchain``: the Light-Chain domain and its salience function (Sec. 3.5.1);
- ``fourier``: Fourier bases (full and decoupled) for linear value functions;
- ``agents``: SARSA(lambda) top level and off-policy Q(lambda) options (Sec. 3.5.2);
- ``experiment``: the whole experiment, its figures and table; ``cli``: ``lfd subgoals``.
"""
