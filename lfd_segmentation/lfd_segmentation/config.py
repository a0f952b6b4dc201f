"""Settings of the BP-AR-HMM segmentation (thesis Ch. 4.4.2; Fox et al. 2009/2014).

Symbols. We use the thesis' / Fox et al. (AOAS 2014) symbols:

- ``ibp_mass`` is the beta-process / IBP mass **alpha** (the toolbox's ``gamma0``; hyperprior
  ``a_gamma = 0.1, b_gamma = 1`` there),
- ``transition_gamma`` is the Dirichlet transition concentration **gamma** (the toolbox's
  ``alpha0``; hyperprior ``a_alpha = b_alpha = 1``),
- ``sticky_kappa`` is the self-transition bias **kappa** (hyperprior ``a_kappa = 100, b_kappa = 1``).

Gamma hyperpriors are shape/rate. Defaults follow the settings Niekum used with the toolbox
(github:HongminWu/BP-AR-HMM ``utilities/test_Scott_Niekum.m``): VAR(1), the hyperpriors above, S0 =
(nu - d - 1) * meanSigma with meanSigma = 2.0 * diag(cov(first differences)) of the preprocessed data
(``getModel.m``: ``nu_delta = (nu - d - 1) * meanSigma``), two initial blocks per sequence, 10 chains
x 1000 sweeps (thesis Ch. 4.5); the kept chain is the one with the largest marginal log likelihood at
its last sweep. Three departures, one setting for every task (issue 11, measured on the robot's
pick-and-place and whiteboard bags, see benchmarks/eval_robot_segmentation.py):

- ``prior_mean = "identity"``: the dynamics matrix is centred on a random walk (M = I) instead of
  M = 0 (a linear attractor to the data mean, which lumps different goals together);
- ``resample_k_precision``: its column precision K = c I is not hand set (the toolbox's K = I, the
  whiteboard's former task setting K = 100 I) but resampled from the modes under a Gamma(1, 1)
  hyperprior, the shared-precision case of the ARD prior on VAR dynamics of Fox, Sudderth, Jordan &
  Willsky (IEEE Trans. Signal Process. 59(4), 2011); on the bags it settles at c ~ 30-70;
- ``nu_offset = 6`` (nu = d + 6, the toolbox's own advice "if oversegmenting, try d+6"), with the
  prior mean of Sigma kept at meanSigma by the (nu - d - 1) factor.

The S0 scale can be resampled the same way (``resample_sigma_scale``, Rasmussen 2000's hierarchical
Wishart scale), but on the nearly deterministic robot data it runs away to its lower bound and every
demonstration gets its own categories (measured), so it is off. So is ``resample_nu``, the IW's degrees of
freedom under a hyperprior (Rasmussen 2000 resamples the Wishart's degrees of freedom too): given the modes'
Sigma_k, nu always prefers a weaker prior than the current one (the modes' noise is 10-500 times below the
first-difference variance), so it runs to the bottom of its grid, nu = d + 1.1, and pick-and-place falls
apart into per-configuration categories (shared 0.33, 14 categories; resampling S0's scale as well: 0.27,
23 categories; issue 11 notes, helper S).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass
class SegmentationConfig:
    # -- MCMC ---------------------------------------------------------------------------------
    chains: int = 10                 # independent chains (thesis: 10)
    iterations: int = 1000           # sweeps per chain (thesis: 1000)
    seed: int = 0                    # master seed; chain c gets its own seed derived from it (reported)
    jobs: int = 0                    # worker processes (0 = one per CPU core, at most `chains`)
    executor: str = "local"          # where the chains run: "local" (worker processes here) or "dask" (executors.py)
    cluster: str = ""                # executor "dask": scheduler address (tcp://host:8786); "" = a LocalCluster of `jobs`
    # -- model --------------------------------------------------------------------------------
    ar_order: int = 1                # r of the VAR(r) emissions (thesis: 1)
    affine: bool = False             # add a constant term to each VAR mode (not in the thesis' setting)
    nu_offset: float = 6.0           # nu = d + nu_offset (toolbox: 2, and "if oversegmenting, try d+6": issue 11's
                                     # measurements on the robot's bags chose 6, with S0 = (nu - d - 1) meanSigma)
    sigma_scale: float = 2.0         # prior mean of Sigma_k = sigma_scale * diag(cov(diff)) (toolbox: 2.0; try 0.75-5.0);
                                     # the IW scale is S0 = (nu - d - 1) times that (toolbox getModel.m)
    k_precision: float = 1.0         # K = k_precision * I, the column precision of the matrix-normal prior on A
                                     # (its starting value: resampled from the data, resample_k_precision below)
    prior_mean: str = "identity"     # M: "identity" (A centred on a random walk y_t = y_{t-1}; default) or "zero" (toolbox)
    # hyperparameter initial values (prior means) and Gamma(shape, rate) hyperpriors
    ibp_mass: float = 0.1            # alpha (IBP mass)
    ibp_mass_prior: tuple = (0.1, 1.0)
    transition_gamma: float = 1.0    # gamma (transition Dirichlet concentration)
    transition_gamma_prior: tuple = (1.0, 1.0)
    sticky_kappa: float = 100.0      # kappa (sticky self-transition bias)
    sticky_kappa_prior: tuple = (100.0, 1.0)
    resample_hyperparameters: bool = True
    # the MNIW prior's scales chosen by the data (Gibbs updates, sampler.Chain._sample_prior_scales):
    # sigma_scale (S0 = sigma_scale (nu - d - 1) diag(cov(diff))) and k_precision (K = k_precision I) start at
    # the values above and are resampled under these Gamma(shape, rate) hyperpriors
    resample_sigma_scale: bool = False
    sigma_scale_prior: tuple = (1.0, 0.5)
    resample_k_precision: bool = True
    k_precision_prior: tuple = (1.0, 1.0)
    # nu too (sampler.Chain._sample_nu): the IW's degrees of freedom nu = d + 1 + e, the excess e drawn given the
    # modes' Sigma_k from a Gamma(shape, rate) hyperprior discretised on a log grid (nu_offset: its starting value)
    resample_nu: bool = False
    nu_excess_prior: tuple = (1.0, 1.0)
    # -- moves --------------------------------------------------------------------------------
    initial_blocks: int = 2          # initial mode sequence: this many blocks per sequence, unique labels
    data_driven_birth: bool = True   # birth proposals fitted on a random window (Hughes et al. 2012)
    birth_window: tuple = (15, 100)  # window length range for data-driven births
    split_merge: bool = True         # split-merge moves (after Hughes et al. 2012), collapsed over theta and eta;
                                     # measured (benchmarks/bench_split_merge.py): higher log likelihood in fewer
                                     # sweeps and fewer spurious categories, at ~ +2-3 ms CPU per sweep
    split_merge_every: int = 1       # one split-merge proposal every this many sweeps
    # -- preprocessing (thesis Ch. 4.4.2 / toolbox) -------------------------------------------
    smoothing_radius: int = 0        # moving-average radius; 0 = none (our recorder already smooths at 10 Hz;
                                     # the toolbox smooths raw joint logs with radius 10)
    min_diff_std: float = 1e-3       # floor (raw units per step) for the first-difference std used to scale a
                                     # dimension, so nearly constant dimensions (a still gripper, a fixed
                                     # orientation) are not blown up into pure noise
    # -- reporting ----------------------------------------------------------------------------
    progress_every: int = 10         # progress callbacks every this many sweeps
    keep_trace: bool = True          # keep every chain's log-likelihood trace

    def to_dict(self) -> dict:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "SegmentationConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names}
        return cls(**kw)

    def replace(self, **kw) -> "SegmentationConfig":
        return dataclasses.replace(self, **{k: v for k, v in kw.items() if v is not None})

    def check(self) -> "SegmentationConfig":
        from lfd_data import DataError
        if self.chains < 1 or self.iterations < 1:
            raise DataError(f"chains and iterations must be >= 1 (got {self.chains}, {self.iterations})")
        if self.ar_order < 1:
            raise DataError(f"ar_order must be >= 1 (got {self.ar_order})")
        if self.nu_offset <= 1.0 or self.sigma_scale <= 0 or self.k_precision <= 0:
            raise DataError("nu_offset must be > 1, sigma_scale and k_precision > 0")
        if self.prior_mean not in ("zero", "identity"):
            raise DataError(f"prior_mean must be 'zero' or 'identity' (got {self.prior_mean!r})")
        if self.initial_blocks < 1:
            raise DataError("initial_blocks must be >= 1")
        if self.jobs < 0:
            raise DataError(f"jobs must be >= 0 (0 = one per CPU core; got {self.jobs})")
        from lfd_segmentation.executors import check_executor
        check_executor(self.executor, self.cluster)
        if self.smoothing_radius < 0:
            raise DataError(f"smoothing_radius must be >= 0 (0 = no smoothing; got {self.smoothing_radius})")
        if not 0 <= self.seed < 2**63:
            raise DataError(f"seed must lie in 0 .. 2**63-1 (got {self.seed})")
        return self


# The settings of the model and its preprocessing that nodes and command lines expose (names are
# SegmentationConfig fields; the MCMC budget, chains / iterations / seed / jobs, is set separately).
MODEL_PARAMETERS = ("ar_order", "affine", "nu_offset", "sigma_scale", "k_precision", "prior_mean", "ibp_mass",
                    "transition_gamma", "sticky_kappa", "resample_hyperparameters", "resample_sigma_scale",
                    "resample_k_precision", "resample_nu", "split_merge", "smoothing_radius", "min_diff_std")


def parameter_defaults(names=MODEL_PARAMETERS) -> dict:
    """{name: default} of SegmentationConfig fields, e.g. for ``declare_parameter``."""
    defaults = SegmentationConfig()
    return {n: getattr(defaults, n) for n in names}


def config_from_parameters(values: dict, **fields) -> SegmentationConfig:
    """A checked SegmentationConfig from ``values`` (field name -> value, as strings from a command
    line or typed from ROS parameters; unknown names are an error), plus explicit ``fields``."""
    from lfd_data import DataError

    kw = {}
    for name, value in values.items():
        if name not in MODEL_PARAMETERS:
            raise DataError(f"unknown segmentation setting {name!r} (known: {', '.join(MODEL_PARAMETERS)})")
        default = getattr(SegmentationConfig, name)
        try:
            if isinstance(default, bool):
                if isinstance(value, str):
                    if value.lower() not in ("true", "false", "1", "0"):
                        raise ValueError(value)
                    value = value.lower() in ("true", "1")
                kw[name] = bool(value)
            else:
                kw[name] = type(default)(value)
        except (TypeError, ValueError):
            raise DataError(f"segmentation setting {name}={value!r} is not a {type(default).__name__}") from None
    return SegmentationConfig(**{**kw, **fields}).check()


def parse_settings(items) -> dict:
    """Command-line settings, e.g. ``["prior_mean=identity", "k_precision=100"]`` (or one string with
    several, space-separated) -> checked ``{name: typed value}``; DataError if one is bad."""
    from lfd_data import DataError

    raw = {}
    for item in items:
        for part in str(item).split():
            name, eq, value = part.partition("=")
            if not eq or not name:
                raise DataError(f"segmentation setting {part!r} is not NAME=VALUE")
            raw[name] = value
    model = config_from_parameters(raw)
    return {n: getattr(model, n) for n in MODEL_PARAMETERS if n in raw}
