"""Gradient tuning of the ZMP restriction slope r (and other traced parameters) with optax: ``ismpc tune``.

Robust IS-MPC (Ch. 7) trades feasibility against conservativeness through r: the restriction
R(t) = r t of (7.8) frees room for the disturbance (Prop. 7), and costs usable ZMP area.
Infeasibility is a discrete event, so the tuner minimizes a soft surrogate over a fixed, seeded
batch of B disturbance draws w^b of the class (7.1)/(7.2) (``disturbances.from_config(cfg, key_b)``):

    J(θ) = μ · (1/B) Σ_b log(1 + V_b(θ)/s_ref)  +  λ · 𝒜(r),     V_b = Σ_k ‖s_k^b(θ)‖₁,

    𝒜(r) = (1/C) Σ_{i=1}^{C} [1 − (1 − R_x(iδ)/h_x)(1 − R_y(iδ)/h_y)],

* θ: r = ``robust.restriction_slope`` (``robust.slope_rule = "given"``) and, optionally, other traced
  scalar config fields (``[tune] params``).
* s_k^b (2,) [m]: the slack of the stability constraint (7.3) at MPC step k of draw b in the
  *slack-relaxed* closed loop: each QP's two stability rows are softened with an exact ℓ1 penalty
  (``qp.soft``, weight ``slack_penalty``, plus ``slack_quadratic`` for ADMM's convergence), so the
  QP stays feasible and s = aᵀU − b is how far x_u lies outside the restricted feasibility region
  (7.9), in the units of the anticipative row (5.29). Exactness of the penalty makes s = 0 and the
  relaxed loop equal to the hard one whenever the hard QP is feasible with multipliers below the
  penalty; so Σ‖s‖₁ vanishes exactly on the draws the controller survives.
* V_b [m]: the total slack of draw b. Once the relaxed loop leaves the region its x_u diverges, and V_b
  grows by orders of magnitude as r falls; the logarithm keeps those draws from swamping the
  gradient while keeping its slope μ/s_ref at V_b = 0, where the kink of J sits. s_ref =
  ``violation_scale`` [m] makes μ = ``violation_weight`` dimensionless, and a draw with V_b > s_ref
  counts as violating in the history (the ADMM tolerance leaves V_b ~ 1e-4 m on surviving draws).
* 𝒜(r): the share of the ZMP box area (half sizes h = robot.zmp_box/2) that the restriction removes,
  averaged over the control horizon's samples: the conservativeness, λ = ``area_weight``.

Gradients go through the ``lax.scan`` of ``ismpc.simulate(..., slack_penalty=...)``: each relaxed
QP is solved by our ADMM (``qp.solve``) and differentiated implicitly on its active set
(``qp.diff.kkt_vjp``); 𝒜 is analytic. Adam (optax) updates θ with a cosine-decayed step
(``learning_rate`` to 5 % of it over ``steps``), so that θ settles at J's kink instead of circling
it, and short memories (β₁ = ``beta1`` = 0.5, β₂ = ``beta2`` = 0.9): below the kink the gradient is
orders of magnitude larger than above it, and Adam's default β₂ = 0.999 would remember that scale
and stall above the kink. r is projected onto r ≥ 0. At the optimum r sits where the batch's last
violation vanishes, i.e. at the empirical minimum of the relaxed loop, as long as μ/s_ref·|dV/dr|
there exceeds λ·d𝒜/dr. The tuned θ is the iterate of least J (J jumps up just below the kink, so
it is the smallest r seen without violations); the last iterate is in the history too.

The tuned r is reported beside Prop. 7's analytic bound (7.11), or (7.21) for a constant
mid-range (``robust.min_restriction_slope``; also the discrete-QP bound
``robust.min_discrete_restriction_slope``), and the *empirical* minimum on the same batch: the
smallest r for which every draw's hard closed loop stays feasible, from a per-draw bisection
(:func:`empirical_min_slope`).

The chance constraint (``--target-failure ε``, ``[tune] target_failure``)
-------------------------------------------------------------------------
The mean above tunes r until every training draw survives: the tuned r is the batch's empirical
minimum, a sample extreme with no stated failure probability. With a target ε the aggregate
becomes the conditional value at risk of the per-draw surrogate x_b = log(1 + V_b/s_ref):

    J(θ) = μ · CVaR_ε'(x)  +  λ · 𝒜(r),   CVaR_α(x) = min_t t + (1/(αB)) Σ_b (x_b − t)₊,   ε' = training_fraction · ε,

the mean of the ⌈ε'B⌉ largest x_b (``loss.cvar``). Why CVaR and not a soft quantile: x_b ≥ 0
vanishes exactly when draw b survives (the ℓ1 penalty is exact), so CVaR_ε'(x) = 0 exactly when at
most ⌊ε'B⌋ draws fail, i.e. the empirical chance constraint P̂(fail) ≤ ε' holds, and J's kink sits
where the batch's failure rate crosses ε'. Among the convex surrogates of the indicator 1[x > 0] it
is the tightest (Nemirovski–Shapiro's CVaR approximation of a chance constraint), it needs no
temperature (a soft quantile's smoothing would shift the kink by its own width), and it is a fixed
weighting of per-draw terms, so its gradient is Σ_b w_b ∇x_b with the draws evaluated in chunks
(``chunk``): 10⁴ draws per step in bounded memory. It is piecewise smooth (the weights change where
two x_b swap ranks); with ε'B < 1 it is max_b x_b, the worst draw, and for ε' → 1 the mean.
Training at ε' < ε (default ε/2) leaves room for the certificate: the empirical ε'-quantile of B
draws is itself a random quantity.

Certification (``tune.certification``): the tuned θ is run in the *hard* closed loop on n =
``certify_draws`` fresh draws, whose keys ``fold_in(PRNGKey(seed), index)`` have indices after the
B training draws (disjoint by construction); the one-sided Clopper–Pearson upper bound U on the
failure probability at confidence 1 − β/R (``stats.upper_bound``) must be ≤ ε. If not, the margin
is raised, r ← max(margin_factor · r, r_max/10), and a new round draws n new draws, up to R =
``certify_rounds`` rounds; every round is reported. Splitting β evenly over the R rounds
(Bonferroni) bounds the probability that any round certifies a θ whose failure probability exceeds
ε by β. n must be at least ln(β/R)/ln(1 − ε) (zero failures must be able to certify); fewer is an
error before anything runs. DIR/result.json holds the tuned and the certified θ, the draws' key
index ranges, the failures and bound of every round, the confidence and the verdict
(``certified`` / ``not certified``). See docs/deviations.md#tune-chance-constraint.

Several parameters: ``params`` may list any traced config field, scalar or vector (θ is their
concatenation): with a saturated R, ``robust.restriction_margin`` (the saturation level d/2 −
margin), and with observer compensation ``robust.observer_poles`` (5,). Each step projects θ onto
r ≥ 0, 0 ≤ margin ≤ d/2, poles ≤ −1/s; ``step_scale`` gives each field its own Adam step
(learning_rate × step_scale), since Adam's step is in the units of θ (r ~ 0.01 m/s, poles ~ 20/s).

A tune file::

    [tune]
    base = "../nao_robust_prop7.toml"   # a preset or a config TOML (relative to this file)
    seed = 0                            # PRNG seed of the disturbance batch
    batch = 16                          # B, disturbance draws
    steps = 40                          # Adam iterations
    learning_rate = 1e-3                # Adam's step [units of θ]
    beta1 = 0.5                         # Adam's β₁ and β₂
    beta2 = 0.9
    params = ["robust.restriction_slope"]
    initial = [0.0]                     # θ_0 (default: the base config's values)
    violation_weight = 1.0              # μ
    violation_scale = 1e-3              # s_ref [m]
    area_weight = 1.0                   # λ
    slack_penalty = 1e3                 # ℓ1 weight of the softened stability rows
    slack_quadratic = 1e3               # ½·weight·s² added to it
    bisection_iterations = 12
    target_failure = 0.01               # ε (omit: the mean surrogate, no certificate)
    confidence = 0.95                   # 1 − β
    training_fraction = 0.5             # ε' = training_fraction · ε
    certify_draws = 1000                # n per round (>= ln(β/R)/ln(1 − ε))
    certify_rounds = 3                  # R
    margin_factor = 1.25                # r ← max(margin_factor · r, r_max/10) after a round that fails
    chunk = 0                           # draws per gradient evaluation (0: all)
    certify_chunk = 1024                # draws per certification evaluation
    step_scale = [1.0]                  # per params entry: its Adam step is learning_rate × this
    [config]                            # overrides of the base config (dotted or nested)
    simulation.duration = 3.0
"""

from ismpc_jax.tune.certification import (Certificate, Round, certify, certify_spec, closed_loop_failures, count_failures,
                                    lip_failure, margin_rule)
from ismpc_jax.tune.loss import (conservativeness, cvar, cvar_weights, draw_keys, draw_terms, indexed_keys,
                                      objective, slope_index, value_and_grad_fn)
from ismpc_jax.tune.optimize import training_keys, tune
from ismpc_jax.tune.references import analytic_bounds, empirical_min_slope
from ismpc_jax.tune.report import figure, result_record, run, table, write_results
from ismpc_jax.tune.spec import (MARGIN, POLES, SLOPE, TuneError, TuneSpec, check_spec, initial_theta, load_spec,
                                 min_certify_draws, parameter_sizes, per_round_confidence, project, spec_from_dict,
                                 step_scales, with_params)

__all__ = ["TuneError", "TuneSpec", "load_spec", "spec_from_dict", "check_spec", "conservativeness", "objective",
           "value_and_grad_fn", "draw_keys", "indexed_keys", "training_keys", "draw_terms", "cvar", "cvar_weights",
           "empirical_min_slope", "analytic_bounds", "tune", "run", "write_results", "result_record", "table", "figure",
           "SLOPE", "MARGIN", "POLES", "parameter_sizes", "with_params", "initial_theta", "step_scales", "project", "slope_index",
           "min_certify_draws", "per_round_confidence", "Round", "Certificate", "certify", "certify_spec",
           "closed_loop_failures", "lip_failure", "count_failures", "margin_rule"]
