"""Hyperparameter and k_th search with Ray Tune + Optuna: ``python -m orv_gym.sweeps.search`` (or ``sweep.py``).

(About 600 lines: the search's command line, its space parsing, the Tune
trainables and the outputs stay together, as the one entry point users run.) Examples::

    # the baseline's k_th for one valve (24 trials, ASHA stops bad ones after 2 validation conditions)
    python -m orv_gym.sweeps.search --target baseline --valve mvs --param kth=0.5:1.0 --trials 24 --out runs/search
    # an algorithm's hyperparameters (each trial trains --timesteps steps, reports every --report-every)
    python -m orv_gym.sweeps.search --target sac --env orv_gym/ORVArm-v1 --param learning_rate=1e-4:3e-3:log \\
        --param gamma=0.95:0.99 --param batch_size='64|128|256' --timesteps 20000 --trials 16
    python -m orv_gym.sweeps.search --config search.yml           # the same settings from a YAML file
    python -m orv_gym.sweeps.search --out runs/search --name NAME --resume   # continue an interrupted search

Objective (minimised): the mean IAE over a fixed *validation* task set
(:data:`orv_gym.tasks.VALIDATION_CONDITIONS`: 9 conditions of the benchmark
task, none of them on the paper, benchmark, fine or held-out test grid),
with the efficiency constraint of the config: a trial whose mean efficiency
is below ``min_efficiency`` gets ``objective = IAE + 1 + shortfall``
(behind every feasible trial, infeasible ones ordered by how far they miss).
Trials report after each validation condition (baseline) or after each
``--report-every`` training steps (algorithms), so ASHA (default) or the
median stopping rule can stop bad trials early. The best trial is the one
with the lowest objective among the trials that ran to the end.

Written into ``OUT/NAME/`` (Tune's experiment folder, which also holds the
search state, so ``--resume`` continues an interrupted search): Tune's
files, ``trials.json`` (every trial: parameters, last report, status),
``best.json`` and ``best_hyperparams.yml`` - an entry in the RL Zoo's
layout, ``{env_id: {...}}``, that ``train.py --hyperparams`` takes as it is
(for a k_th search: the training defaults of ``--train-algo`` with the
best ``kth`` in their ``env_kwargs``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orv_gym import ENV_IDS
from orv_gym.atomic_files import atomic_write_text
from orv_gym.tasks import VALIDATION_CONDITIONS

from . import SweepError

INFEASIBLE_PENALTY = 1.0
BASELINE_PARAMS = ("kth",)
VALVE_ENV_IDS = ENV_IDS  # valve -> the latest env id
CONFIG_KEYS = ("target", "env", "valve", "param", "trials", "scheduler", "min_efficiency", "timesteps",
               "report_every", "hyperparams", "train_algo", "seed", "out", "name", "grace_period", "concurrency")


@dataclass(frozen=True)
class Dimension:
    name: str
    kind: str  # "float" | "log" | "int" | "choice"
    low: float | None = None
    high: float | None = None
    choices: tuple = ()

    def tune(self):
        from ray import tune

        if self.kind == "choice":
            return tune.choice(list(self.choices))
        if self.kind == "int":
            return tune.randint(int(self.low), int(self.high) + 1)
        if self.kind == "log":
            return tune.loguniform(self.low, self.high)
        return tune.uniform(self.low, self.high)

    def describe(self) -> str:
        if self.kind == "choice":
            return "|".join(str(c) for c in self.choices)
        return f"{self.low!r}:{self.high!r}" + ("" if self.kind == "float" else f":{self.kind}")


# ---------------------------------------------------------------------------
# the search space


def parse_dimension(text: str) -> Dimension:
    """``NAME=LO:HI`` (uniform), ``NAME=LO:HI:log``, ``NAME=LO:HI:int``, ``NAME=A|B|C`` (choice)."""
    import yaml

    name, eq, spec = str(text).partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name:
        raise SweepError(f"--param {text!r}: expected NAME=LO:HI[:log|:int] or NAME=A|B|C")
    if "|" in spec or spec.startswith("[") or (":" not in spec):
        raw = spec.strip("[]")
        parts = [p.strip() for p in raw.replace(",", "|").split("|")] if raw else []
        parts = [p for p in parts if p]
        if not parts:
            raise SweepError(f"--param {text!r}: empty search space (no choice given)")
        choices = tuple(dict.fromkeys(yaml.safe_load(p) for p in parts))
        return Dimension(name, "choice", choices=choices)
    fields = [p.strip() for p in spec.split(":")]
    kind = "float"
    if len(fields) == 3:
        kind = fields[2].lower()
        if kind not in ("log", "int", "float"):
            raise SweepError(f"--param {text!r}: the third field must be log or int, got {fields[2]!r}")
        fields = fields[:2]
    if len(fields) != 2:
        raise SweepError(f"--param {text!r}: expected NAME=LO:HI[:log|:int]")
    try:
        low, high = float(fields[0]), float(fields[1])
    except ValueError:
        raise SweepError(f"--param {text!r}: bounds {fields[0]!r}, {fields[1]!r} are not numbers") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise SweepError(f"--param {text!r}: bounds must be finite")
    if low > high:
        raise SweepError(f"--param {text!r}: inverted search space ({low:g} > {high:g})")
    if low == high:
        raise SweepError(f"--param {text!r}: empty search space ({low:g} = {high:g}); give LO < HI")
    if kind == "log" and low <= 0:
        raise SweepError(f"--param {text!r}: a log range needs LO > 0")
    if kind == "int" and (low != int(low) or high != int(high)):
        raise SweepError(f"--param {text!r}: an int range needs integer bounds")
    return Dimension(name, kind, low, high)


def _dimension_from_config(name: str, value: Any) -> Dimension:
    if isinstance(value, dict):
        if "choices" in value:
            choices = value["choices"] or []
            return parse_dimension(f"{name}=" + "|".join(json.dumps(c) for c in choices))
        kind = "log" if value.get("log") else ("int" if value.get("int") else "float")
        return parse_dimension(f"{name}={value.get('low')}:{value.get('high')}:{kind}")
    if isinstance(value, list):
        return parse_dimension(f"{name}=" + "|".join(json.dumps(c) for c in value))
    return parse_dimension(f"{name}={value}")


def check_space(target: str, env_id: str, dims: Sequence[Dimension]) -> None:
    """Refuse an empty space, a duplicate, an unknown parameter, a k_th outside (0, 1]."""
    if not dims:
        raise SweepError("empty search space: give at least one --param NAME=LO:HI")
    names = [d.name for d in dims]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SweepError(f"search parameter(s) {dup} given twice")
    if target == "baseline":
        unknown = [n for n in names if n not in BASELINE_PARAMS]
        if unknown:
            raise SweepError(
                f"unknown search parameter(s) {unknown} for --target baseline; it takes {list(BASELINE_PARAMS)}"
            )
        for d in dims:
            values = d.choices if d.kind == "choice" else (d.low, d.high)
            if any(not isinstance(v, (int, float)) or not (0 < float(v) <= 1) for v in values):
                raise SweepError(f"search parameter kth={d.describe()}: k_th values must be in (0, 1]")
        return
    from orv_gym import training

    cls = training.algorithm(target)
    import inspect

    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env", "seed", "device",
                                                                   "tensorboard_log", "verbose", "_init_setup_model"}
    unknown = [n for n in names if n not in accepted]
    if unknown:
        raise SweepError(f"unknown search parameter(s) {unknown} for {cls.__name__}; it takes {sorted(accepted)}")


# ---------------------------------------------------------------------------
# trials (run inside Ray workers)


def _objective(iae: float, efficiency: float | None, min_efficiency: float | None) -> tuple[float, bool]:
    if min_efficiency is None:
        return iae, True
    eff = -math.inf if efficiency is None else efficiency
    if eff >= min_efficiency:
        return iae, True
    shortfall = min(min_efficiency - eff, 1.0) if math.isfinite(eff) else 1.0
    return iae + INFEASIBLE_PENALTY + shortfall, False


def _report(iaes: list[float], effs: list[float | None], setup: dict[str, Any], step: int) -> dict[str, Any]:
    iae = float(sum(iaes) / len(iaes))
    good = [e for e in effs if e is not None]
    eff = float(sum(good) / len(good)) if len(good) == len(effs) else None  # a failed roll-out: undefined
    objective, feasible = _objective(iae, eff, setup["min_efficiency"])
    return {"objective": objective, "iae": iae, "efficiency": eff, "feasible": feasible, "step": step,
            "conditions": len(iaes)}


def baseline_trial(config: dict[str, Any], setup: dict[str, Any]) -> None:
    """The baseline with ``config['kth']`` on the validation conditions, one report per condition (running mean)."""
    from ray import tune

    from orv_gym import evaluation

    spec = evaluation.baseline_spec(float(config["kth"]))
    iaes, effs = [], []
    for i, (rise, mass) in enumerate(setup["conditions"]):
        row = evaluation.run_job(evaluation.Job(spec, setup["valve"], (evaluation.Condition(rise, mass),))).rows[0]
        iaes.append(float(row["iae"]))
        effs.append(row["efficiency"])
        tune.report(_report(iaes, effs, setup, i + 1))


def algorithm_trial(config: dict[str, Any], setup: dict[str, Any]) -> None:
    """Train ``setup['algo']`` with the trial's hyperparameters; every ``report_every`` steps, roll the
    deterministic policy out on the validation conditions and report."""
    import numpy as np
    import torch
    from ray import tune

    from orv_gym import evaluation, training

    torch.set_num_threads(1)
    hp = {**setup["base_hp"], **config}
    env_kwargs = dict(hp.pop("env_kwargs", {}) or {})
    for key in ("n_timesteps", "n_envs"):
        hp.pop(key, None)
    normalize = hp.pop("normalize", None)
    normalize = {"norm_obs": True, "norm_reward": False} if normalize is True else (normalize or None)
    policy = hp.pop("policy", "MlpPolicy")
    wrapper = hp.pop("vec_env_wrapper", None)
    cls = training.algorithm(setup["algo"])
    seed = setup["seed"]
    env = training.make_vec_env(setup["env_id"], 1, seed, env_kwargs, "dummy")
    # the recipe's reward wrapper, as train.py applies it (the training env only)
    env = training.envs.apply_vec_env_wrapper(env, wrapper, setup["env_id"], env_kwargs, "the sweep's hyperparameters")
    if normalize:
        from stable_baselines3.common.vec_env import VecNormalize

        env = VecNormalize(env, **normalize)
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(seed)
    model = cls(policy, env, seed=seed, device="cpu", verbose=0, **training.config.constructor_kwargs(hp))
    dropped = evaluation.policies.FORCED_ENV_KWARGS + evaluation.policies.RANDOMIZATION_ENV_KWARGS
    eval_kwargs = {k: v for k, v in env_kwargs.items() if k not in dropped}
    conditions = [evaluation.Condition(r, m) for r, m in setup["conditions"]]
    eval_env = evaluation.make_env(setup["env_id"], eval_kwargs, conditions)

    def act(obs, first):
        o = env.normalize_obs(obs) if normalize else obs
        action, _ = model.predict(o, deterministic=True)
        return np.asarray(action)

    total, every = setup["timesteps"], setup["report_every"]
    done = 0
    while done < total:
        chunk = min(every, total - done)
        model.learn(total_timesteps=chunk, reset_num_timesteps=False, progress_bar=False)
        done += chunk
        iaes, effs = [], []
        for c in conditions:
            m = evaluation.episode_metrics(evaluation.rollout(eval_env, act, c, seed=0))
            iaes.append(float(m["iae"]))
            effs.append(m["efficiency"] if m["status"] == "ok" else None)
        tune.report(_report(iaes, effs, setup, done))
    env.close()
    eval_env.close()


# ---------------------------------------------------------------------------
# progress: one line for the whole search


def _progress_callback(total: int, max_iterations: int, enabled: bool):
    from ray import tune
    from tqdm import tqdm

    class Progress(tune.Callback):
        def __init__(self) -> None:
            self.bar = self._new_bar()
            self.running, self.failed, self.stopped, self.best = set(), 0, 0, None

        @staticmethod
        def _new_bar():
            return tqdm(total=total, unit="trial", desc="search", disable=not enabled, file=sys.stderr,
                        dynamic_ncols=True)

        # Tune pickles its callbacks into the experiment state (for --resume); a live tqdm
        # bar (it wraps sys.stderr) does not survive that, so it is left out and remade
        def __getstate__(self):
            state = dict(self.__dict__)
            state["bar"] = None
            return state

        def __setstate__(self, state):
            self.__dict__.update(state)
            self.bar = self._new_bar()

        def _show(self) -> None:
            best = "-" if self.best is None else f"{self.best:.5g}"
            self.bar.set_postfix_str(f"running {len(self.running)}, failed {self.failed}, stopped early "
                                     f"{self.stopped}, best objective {best}", refresh=True)

        def on_trial_start(self, iteration, trials, trial, **info):
            self.running.add(trial.trial_id)
            self._show()

        def on_trial_complete(self, iteration, trials, trial, **info):
            self.running.discard(trial.trial_id)
            last = trial.last_result or {}
            if int(last.get("training_iteration", 0)) < max_iterations:
                self.stopped += 1
            elif "objective" in last and (self.best is None or last["objective"] < self.best):
                self.best = float(last["objective"])
            self.bar.update(1)
            self._show()

        def on_trial_error(self, iteration, trials, trial, **info):
            self.running.discard(trial.trial_id)
            self.failed += 1
            self.bar.update(1)
            self._show()

        def on_experiment_end(self, trials, **info):
            self.bar.close()

    return Progress()


# ---------------------------------------------------------------------------
# command line


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m orv_gym.sweeps.search", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=None, help="YAML file with any of the options below (flags override it)")
    p.add_argument("--target", default=None,
                   help="baseline (its k_th) or an algorithm: sac, td3, ppo, ... (default baseline)")
    p.add_argument("--env", default=None, help=f"env id (default {ENV_IDS['orv']}; --valve sets it for the baseline)")
    p.add_argument("--valve", default=None, choices=sorted(VALVE_ENV_IDS), help="baseline target: the valve")
    p.add_argument("--param", action="append", default=None, metavar="NAME=SPACE",
                   help="a search dimension: NAME=LO:HI, NAME=LO:HI:log, NAME=LO:HI:int or NAME=A|B|C (repeat)")
    p.add_argument("--trials", type=int, default=None, help="number of trials (default 24)")
    p.add_argument("--scheduler", choices=("asha", "median", "none"), default=None,
                   help="early stopping (default asha)")
    p.add_argument("--grace-period", type=int, default=None, help="reports before a trial may be stopped (default 2)")
    p.add_argument("--min-efficiency", type=float, default=None,
                   help="efficiency constraint: mean validation efficiency at least this (default: none)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="algorithm target: training steps per trial (default 20000)")
    p.add_argument("--report-every", type=int, default=None,
                   help="algorithm target: steps between reports (default timesteps/4)")
    p.add_argument("--hyperparams", default=None,
                   help="base hyperparameters (default: the shipped orv_gym/hyperparams/<algo>.yml)")
    p.add_argument("--train-algo", default=None,
                   help="baseline target: the algorithm entry best_hyperparams.yml gets (default sac)")
    p.add_argument("--seed", type=int, default=None, help="Optuna sampler seed and training seed (default 0)")
    p.add_argument("--out", default=None, help="Tune storage folder (default runs/search)")
    p.add_argument("--name", default=None, help="experiment name (default search_<target>_<valve or env>)")
    p.add_argument("--concurrency", type=int, default=None, help="trials at a time (default: the cluster's CPUs)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted search OUT/NAME")
    p.add_argument("--ray-address", default=None, help="cluster to join (default RAY_ADDRESS, else embedded Ray)")
    p.add_argument("--no-progress", action="store_true")
    return p


DEFAULTS = {"target": "baseline", "trials": 24, "scheduler": "asha", "grace_period": 2, "timesteps": 20000,
            "train_algo": "sac", "seed": 0, "out": "runs/search"}


def resolve(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """Flags over the config file over the defaults; every check before anything is written."""
    import yaml

    cfg: dict[str, Any] = {}
    if args.resume:  # the settings the search started with (search.json), flags may not change them
        if not args.name:
            raise SweepError("--resume needs the --name of the search (its folder under --out)")
        saved_file = Path(args.out or DEFAULTS["out"]).resolve() / args.name / "search.json"
        try:
            saved = json.loads(saved_file.read_text())
        except (OSError, json.JSONDecodeError):
            raise SweepError(f"--resume: {str(saved_file.parent)!r} holds no search to resume") from None
        cfg = {k: saved[k] for k in CONFIG_KEYS if saved.get(k) is not None and k != "param"}
        cfg["param_dims"] = [parse_dimension(f"{k}={v}") for k, v in saved.get("space", {}).items()]
        args.param = None
    elif args.config:
        try:
            cfg = yaml.safe_load(Path(args.config).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise SweepError(f"--config {args.config!r}: cannot read it: {' '.join(str(exc).split())}") from None
        if not isinstance(cfg, dict):
            raise SweepError(f"--config {args.config!r}: expected a mapping of option names")
        cfg = {k.replace("-", "_"): v for k, v in cfg.items()}
        if "space" in cfg:
            space = cfg.pop("space") or {}
            if not isinstance(space, dict):
                raise SweepError(f"--config {args.config!r}: 'space' must map parameter names to ranges")
            cfg["param_dims"] = [_dimension_from_config(k, v) for k, v in space.items()]
        unknown = sorted(set(cfg) - set(CONFIG_KEYS) - {"param_dims"})
        if unknown:
            raise SweepError(f"--config {args.config!r}: unknown option(s) {unknown}; known: {sorted(CONFIG_KEYS)} "
                             "and space")
    s: dict[str, Any] = dict(DEFAULTS)
    s.update({k: v for k, v in cfg.items() if v is not None and k in CONFIG_KEYS})
    s.update({k: v for k, v in vars(args).items() if v is not None and k in CONFIG_KEYS})
    target = str(s["target"]).lower()
    s["target"] = target
    dims = list(cfg.get("param_dims", []))
    params = args.param if args.param is not None else (cfg.get("param") or [])
    if args.param is not None:
        dims = []
    dims += [parse_dimension(t) for t in ([params] if isinstance(params, str) else params)]
    if not dims and not args.config and args.param is None and target == "baseline":
        dims = [parse_dimension("kth=0.5:1.0")]
    if target == "baseline":
        valve = s.get("valve")
        env = s.get("env")
        if valve is None:
            valve = next((v for v, e in VALVE_ENV_IDS.items() if e == (env or VALVE_ENV_IDS["orv"])), None)
            if valve is None:
                raise SweepError(f"--env {env!r}: expected one of {sorted(VALVE_ENV_IDS.values())}")
        if valve not in VALVE_ENV_IDS:
            raise SweepError(f"--valve {valve!r}: expected one of {sorted(VALVE_ENV_IDS)}")
        s["valve"], s["env"] = valve, VALVE_ENV_IDS[valve]
    else:
        s["env"] = s.get("env") or VALVE_ENV_IDS["orv"]
        if s["env"] not in VALVE_ENV_IDS.values():
            raise SweepError(f"--env {s['env']!r}: expected one of {sorted(VALVE_ENV_IDS.values())}")
    check_space(target, s["env"], dims)
    s["dims"] = dims
    for key, low in (("trials", 1), ("grace_period", 1), ("timesteps", 1)):
        if int(s[key]) < low:
            raise SweepError(f"--{key.replace('_', '-')} {s[key]!r}: must be >= {low}")
    if s.get("min_efficiency") is not None and not (0 <= float(s["min_efficiency"]) <= 1):
        raise SweepError(f"--min-efficiency {s['min_efficiency']!r}: must be in [0, 1]")
    s["report_every"] = int(s.get("report_every") or max(1, int(s["timesteps"]) // 4))
    if s["report_every"] < 1:
        raise SweepError(f"--report-every {s['report_every']!r}: must be >= 1")
    from orv_gym import training

    algo = target if target != "baseline" else str(s["train_algo"]).lower()
    training.algorithm(algo)  # raises naming an unknown algorithm
    s["algo"] = algo
    try:
        s["base_hp"] = training.load_hyperparams(s.get("hyperparams"), s["env"], algo)
    except training.TrainingError as exc:
        raise SweepError(str(exc)) from None
    s["hyperparams"] = str(Path(s.get("hyperparams") or training.HYPERPARAMS_FILE).resolve())
    s["out"] = str(Path(s["out"]).resolve())
    s["name"] = s.get("name") or f"search_{target}_{s['valve'] if target == 'baseline' else s['env'].split('/')[-1]}"
    if os.sep in s["name"] or not s["name"].strip("."):
        raise SweepError(f"--name {s['name']!r}: must be a plain folder name")
    exp = Path(s["out"]) / s["name"]
    if args.resume and not (exp / "search.json").is_file():
        raise SweepError(f"--resume: {str(exp)!r} holds no search to resume")
    if not args.resume and exp.exists():
        raise SweepError(f"{str(exp)!r} already holds a search; add --resume or choose another --name")
    return s


def _setup(s: dict[str, Any]) -> dict[str, Any]:
    return {"conditions": [list(c) for c in VALIDATION_CONDITIONS], "valve": s.get("valve"), "env_id": s["env"],
            "algo": s["algo"], "base_hp": s["base_hp"], "seed": int(s["seed"]), "timesteps": int(s["timesteps"]),
            "report_every": int(s["report_every"]), "min_efficiency": s.get("min_efficiency")}


def max_iterations(s: dict[str, Any]) -> int:
    if s["target"] == "baseline":
        return len(VALIDATION_CONDITIONS)
    return math.ceil(int(s["timesteps"]) / int(s["report_every"]))


def run_search(s: dict[str, Any], resume: bool = False, progress: bool = True, address: str | None = None):
    """Run (or resume) the Tune experiment; write trials.json, best.json and best_hyperparams.yml."""

    from . import backend as B

    B.init(address)
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the legacy reporter: verbose=0 prints nothing
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "1000")
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler, MedianStoppingRule
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    exp = Path(s["out"]) / s["name"]
    setup = _setup(s)
    fn = baseline_trial if s["target"] == "baseline" else algorithm_trial
    trainable = tune.with_resources(tune.with_parameters(fn, setup=setup), {"cpu": 1})
    n_iter = max_iterations(s)
    callback = _progress_callback(int(s["trials"]), n_iter, progress)
    concurrency = int(s.get("concurrency") or B.cluster_cpus())
    started = time.perf_counter()
    if resume:
        tuner = tune.Tuner.restore(str(exp), trainable=trainable, resume_unfinished=True, resume_errored=True)
    else:
        atomic_write_text(exp / "search.json", json.dumps(_public(s), indent=2))
        searcher = ConcurrencyLimiter(OptunaSearch(seed=int(s["seed"])), max_concurrent=concurrency)
        if s["scheduler"] == "asha":
            scheduler = ASHAScheduler(time_attr="training_iteration", max_t=n_iter,
                                      grace_period=min(int(s["grace_period"]), n_iter), reduction_factor=2)
        elif s["scheduler"] == "median":
            scheduler = MedianStoppingRule(time_attr="training_iteration", grace_period=int(s["grace_period"]),
                                           min_samples_required=2)
        else:
            scheduler = FIFOScheduler()
        tuner = tune.Tuner(
            trainable,
            param_space={d.name: d.tune() for d in s["dims"]},
            tune_config=tune.TuneConfig(metric="objective", mode="min", search_alg=searcher, scheduler=scheduler,
                                        num_samples=int(s["trials"]), max_concurrent_trials=concurrency,
                                        reuse_actors=True),
            run_config=tune.RunConfig(name=s["name"], storage_path=s["out"], verbose=0, callbacks=[callback],
                                      log_to_file=True),
        )
    grid = tuner.fit()
    wall = time.perf_counter() - started
    return write_outputs(s, exp, grid, n_iter, wall)


def _public(s: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in s.items() if k not in ("dims", "base_hp")}
    out["space"] = {d.name: d.describe() for d in s["dims"]}
    out["validation_conditions"] = [list(c) for c in VALIDATION_CONDITIONS]
    return out


def trial_table(grid, n_iter: int) -> list[dict[str, Any]]:
    rows = []
    for r in grid:
        m = r.metrics or {}
        params = {k: v for k, v in (r.config or {}).items()}
        rows.append({"trial_id": m.get("trial_id"), "params": params, "objective": m.get("objective"),
                     "iae": m.get("iae"), "efficiency": m.get("efficiency"), "feasible": m.get("feasible"),
                     "reports": m.get("training_iteration", 0), "complete": m.get("training_iteration", 0) >= n_iter,
                     "error": None if r.error is None else " ".join(str(r.error).split())[:300],
                     "wall_s": m.get("time_total_s")})
    rows.sort(key=lambda t: (str(t["trial_id"])))
    return rows


def best_trial(trials: list[dict[str, Any]]) -> dict[str, Any] | None:
    done = [t for t in trials if t["complete"] and t["error"] is None and t["objective"] is not None]
    return min(done, key=lambda t: t["objective"]) if done else None


def best_entry(s: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """The best configuration in the RL Zoo's layout, {env_id: entry} for one algorithm.

    ``train.py --algo ALGO --hyperparams best_hyperparams.yml`` and
    ``rl_zoo3.train --algo ALGO --conf-file best_hyperparams.yml`` both take it as it is.
    """
    entry = dict(s["base_hp"])
    if s["target"] == "baseline":
        entry["env_kwargs"] = {**(entry.get("env_kwargs") or {}), "kth": float(params["kth"])}
    else:
        entry.update(params)
    return {s["env"]: entry}


def _plain(value):
    """numpy scalars -> Python, for YAML / JSON."""
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_outputs(s, exp: Path, grid, n_iter: int, wall_s: float) -> dict[str, Any]:
    import yaml

    trials = _plain(trial_table(grid, n_iter))
    best = best_trial(trials)
    atomic_write_text(exp / "trials.json", json.dumps({"trials": trials, "wall_s": wall_s}, indent=2))
    result = {"best": best, "trials": len(trials), "complete": sum(t["complete"] for t in trials),
              "failed": sum(t["error"] is not None for t in trials), "wall_s": wall_s,
              "objective": "mean validation IAE (rad s)" + (
                  f", efficiency >= {s['min_efficiency']} (else IAE + {INFEASIBLE_PENALTY} + shortfall)"
                  if s.get("min_efficiency") is not None else ""),
              "validation_conditions": [list(c) for c in VALIDATION_CONDITIONS]}
    atomic_write_text(exp / "best.json", json.dumps(result, indent=2))
    if best is not None:
        header = (f"# best of {result['trials']} trials ({s['target']} on {s['env']}): objective "
                  f"{best['objective']:.6g}, params {best['params']}\n"
                  f"# use: python train.py --env {s['env']} --algo {s['algo']} "
                  f"--hyperparams {exp / 'best_hyperparams.yml'}\n")
        atomic_write_text(exp / "best_hyperparams.yml",
                            header + yaml.safe_dump(_plain(best_entry(s, best["params"])), sort_keys=False))
    if s["target"] == "baseline":
        from orv_gym.plotting import plot_kth_search

        plot_kth_search(trials, exp / "kth_curve.png", f"k_th search, {s['env']} (validation conditions)")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        s = resolve(parser, args)
        result = run_search(s, resume=args.resume, progress=not args.no_progress, address=args.ray_address)
    except SweepError as exc:
        print(f"search: error: {exc}", file=sys.stderr)
        return 2
    exp = Path(s["out"]) / s["name"]
    best = result["best"]
    print(f"{result['trials']} trials ({result['complete']} to the end, {result['failed']} failed) in "
          f"{result['wall_s']:.1f} s")
    if best is None:
        print("no trial ran to the end", file=sys.stderr)
        return 1
    print(f"best: {best['params']} objective {best['objective']:.6g} (IAE {best['iae']:.6g}, efficiency "
          f"{best['efficiency'] if best['efficiency'] is None else format(best['efficiency'], '.4f')})")
    if not best["feasible"]:
        print(f"note: no trial met the efficiency constraint (efficiency >= {s['min_efficiency']}); "
              "the best is the one that missed it least", file=sys.stderr)
    print(f"wrote {exp / 'best_hyperparams.yml'}, {exp / 'best.json'}, {exp / 'trials.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
