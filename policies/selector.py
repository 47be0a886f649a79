"""Search-then-distil: a network that picks one scripted variant per episode.

The scripted controller closes every grasp the same way; one of a few fixed corrections
(a squeeze, the wrist a centimetre deeper or shallower) often lifts a reference it drops,
but no single correction suits every reference (docs/policies.md, "PPO on the data set").
This module learns which one to use:

:func:`distil` (``semgrasp-env distil``) does the three steps below and writes the student:

1. :func:`search_variants` runs each of the :data:`VARIANTS` on each training reference
   (the per-reference search; resumable through a cache folder).
2. :func:`fit_selector` regresses a small network on those verdicts: from the episode's
   first observation it predicts which variants lift, and the student picks the likeliest.
3. :class:`VariantSelector` is the student as a controller: SB3's ``predict``, so
   :func:`~policies.evaluation.evaluate` and ``benchmarks/policy_eval.py`` run it as they
   run a PPO policy. It acts only through the env's residual actions: the grasp it is
   given is executed, never replaced.

A variant is executed by :class:`VariantController`: :class:`ScriptedGrasp` with the
variant's squeeze, plus a constant wrist residual along the palm normal. The lift envs turn
every grasp palm-down (the palm normal is the world's -z, tested), so that residual is the
wrist's z target moved by ``-wrist_offset_m``.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from semgrasp_env.policies.errors import ConfigError, PolicyFileError

from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.envs.observation import observation_layout

if TYPE_CHECKING:
    from semgrasp_env.envs.hands import LiftHand

__all__ = [
    "SCRIPTED_VARIANT",
    "VARIANTS",
    "SelectorFit",
    "Variant",
    "VariantController",
    "VariantSelector",
    "chosen_labels",
    "distil",
    "first_observations",
    "fit_selector",
    "search_variants",
]


class Variant(NamedTuple):
    """One scripted correction.

    Attributes:
        squeeze: :class:`ScriptedGrasp`'s squeeze (share of reference minus open pose).
        wrist_offset_m: Wrist target moved along the palm normal (m), + towards the object.
    """

    squeeze: float
    wrist_offset_m: float


#: The 15 variants of the search: 5 squeezes x the wrist 1 cm back, at, or 1 cm deeper.
VARIANTS: tuple[Variant, ...] = tuple(
    Variant(s, o) for s, o in itertools.product((0.0, 0.15, 0.3, 0.6, 1.0), (-0.01, 0.0, 0.01))
)

#: Index of the scripted controller itself (no squeeze, the wrist at the reference).
SCRIPTED_VARIANT = VARIANTS.index(Variant(0.0, 0.0))


class VariantController:
    """Execute one :class:`Variant` through the env's residual actions (SB3 ``predict``).

    Args:
        hand: "mano" or "shadow", or the env's :class:`~semgrasp_env.envs.hands.LiftHand`.
        variant: The correction.
    """

    def __init__(self, hand: str | LiftHand, variant: Variant) -> None:
        from semgrasp_env.envs.hands import lift_hand

        hand = lift_hand(hand) if isinstance(hand, str) else hand
        self.hand, self.variant = hand.name, Variant(*variant)
        self._scripted = ScriptedGrasp(hand=hand, squeeze=self.variant.squeeze)
        scale = hand.action_scale()
        self._wrist = np.zeros(len(scale), dtype=np.float32)
        # The palm faces the world's -z in the lift envs: "towards the object" is down.
        self._wrist[2] = -self.variant.wrist_offset_m / scale[2]
        if abs(self._wrist[2]) > 1:
            raise ConfigError(
                f"wrist offset {self.variant.wrist_offset_m} m exceeds the action's "
                f"wrist range ({scale[2]} m)"
            )

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        return np.clip(self._scripted(obs) + self._wrist, -1.0, 1.0).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style: ``(action, state)``; stateless and deterministic."""
        return self(observation), state


def _variant_job(job) -> tuple[int, int, list[bool]]:
    v, start, hand, grasps, env_kwargs = job
    from semgrasp_env.policies.evaluation import evaluate

    result = evaluate(
        VariantController(hand, VARIANTS[v]), grasps, hand=hand, env_kwargs=env_kwargs,
        seed=start,
    )  # fmt: skip
    return v, start, [o.success for o in result.outcomes]


def search_variants(
    grasps,
    hand: str,
    *,
    cache_dir: str | os.PathLike | None = None,
    workers: int = 1,
    chunk: int = 100,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
) -> NDArray[np.bool_]:
    """Run every variant on every reference: the labels of the student.

    Episode ``i`` is reset with seed ``i`` (as :func:`~policies.evaluation.evaluate` and the
    scripted rows of ``policy_eval`` do), under the nominal physics.

    Args:
        grasps: Grasp file or list.
        hand: "mano" or "shadow".
        cache_dir: Folder for finished pieces (one JSON per variant and chunk); a rerun
            with the same folder skips those made for the same references, variant and env
            keyword arguments (resume after an interruption).
        workers: Processes.
        chunk: References per piece of work.
        env_kwargs: Env keyword arguments.
        progress: Show a tqdm bar.

    Returns:
        ``(len(grasps), len(VARIANTS))`` booleans: did variant ``v`` lift reference ``i``.
    """
    from semgrasp_env.policies.environment import load_grasp_set
    from tqdm.auto import tqdm

    from semgrasp_env.envs.hands import lift_hand

    grasp_list = list(load_grasp_set(grasps, hand))
    lift_hand(hand)  # a bad name fails here, not in every worker
    cache = Path(cache_dir) if cache_dir is not None else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    labels = np.zeros((len(grasp_list), len(VARIANTS)), dtype=bool)
    ids = [g.id for g in grasp_list]
    kwargs = dict(env_kwargs or {})

    def piece_file(v: int, start: int) -> Path:
        return cache / f"{hand}-v{v:02d}-{start:06d}.json"

    def key(v: int, start: int) -> dict[str, Any]:
        # What a cached piece must match to be reused: its references, variant and env.
        return {"ids": ids[start : start + chunk], "variant": list(VARIANTS[v]),
                "env_kwargs": json.loads(json.dumps(kwargs, default=repr))}  # fmt: skip

    jobs = []
    for v in range(len(VARIANTS)):
        for start in range(0, len(grasp_list), chunk):
            piece = grasp_list[start : start + chunk]
            if cache is not None and piece_file(v, start).is_file():
                try:
                    saved = json.loads(piece_file(v, start).read_text())
                except (OSError, ValueError):
                    saved = {}  # unreadable: run the piece again
                if {k: saved.get(k) for k in ("ids", "variant", "env_kwargs")} == key(v, start):
                    labels[start : start + len(piece), v] = saved["success"]
                    continue
            jobs.append((v, start, hand, piece, kwargs))
    bar = tqdm(total=len(jobs), desc=f"{hand} variant search", disable=not progress)

    def done(v, start, ok):
        labels[start : start + len(ok), v] = ok
        if cache is not None:
            tmp = piece_file(v, start).with_suffix(".tmp")
            tmp.write_text(json.dumps({**key(v, start), "success": ok}))
            os.replace(tmp, piece_file(v, start))  # whole or absent, even if interrupted
        bar.update()

    try:
        if workers <= 1:
            for job in jobs:
                done(*_variant_job(job))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                for result in pool.map(_variant_job, jobs):
                    done(*result)
    finally:
        bar.close()
    return labels


def first_observations(grasps, hand: str, *, env_kwargs: dict[str, Any] | None = None):
    """The first observation of each reference's episode (reset seed ``i``): (N, obs)."""
    from semgrasp_env.policies.environment import load_grasp_set, make_env

    grasp_set = load_grasp_set(grasps, hand)
    env = make_env(hand, grasp_set, env_kwargs=dict(env_kwargs or {}))
    try:
        return np.array(
            [env.reset(seed=i, options={"grasp_index": i})[0] for i in range(len(grasp_set))]
        )
    finally:
        env.close()


def _network(n_in: int, n_out: int, hidden: int):
    import torch

    return torch.nn.Sequential(
        torch.nn.Linear(n_in, hidden), torch.nn.ReLU(), torch.nn.Dropout(0.2),
        torch.nn.Linear(hidden, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, n_out),
    )  # fmt: skip


class VariantSelector:
    """The student: picks a variant from an episode's first observation, then executes it.

    ``predict`` chooses anew whenever an observation's ``time`` entry is 0 (a reset) and
    keeps the choice for that row of the batch until the next reset.

    Args:
        hand: "mano" or "shadow".
        state_dict: Weights of the network (see :func:`fit_selector`).
        obs_mean: Observation normalisation, mean (obs,).
        obs_std: Observation normalisation, standard deviation (obs,).
        hidden: Width of the network's two hidden layers.
        metadata: Anything JSON-like to keep with the model (its training record).
    """

    def __init__(self, hand, state_dict, obs_mean, obs_std, *, hidden=128, metadata=None):
        import torch

        from semgrasp_env.envs.hands import lift_hand

        self.hand = hand
        self.obs_mean = np.asarray(obs_mean, dtype=np.float32)
        self.obs_std = np.asarray(obs_std, dtype=np.float32)
        self.hidden = int(hidden)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self._net = _network(len(self.obs_mean), len(VARIANTS), self.hidden)
        self._net.load_state_dict(state_dict)
        self._net.eval()
        self._torch = torch
        body = lift_hand(hand)
        layout = observation_layout(body.nq - 6, len(body.keypoint_sites), len(body.link_bodies))
        self._time = layout["time"].start
        self._nu = len(body.action_scale())
        self._controllers = [VariantController(body, v) for v in VARIANTS]  # one hand for all
        self._chosen: dict[int, int] = {}

    @property
    def name(self) -> str:
        return f"selector ({self.hand})"

    def scores(self, first_obs: NDArray) -> NDArray[np.float32]:
        """Predicted log-odds that each variant lifts: (n, len(VARIANTS))."""
        x = np.asarray(first_obs, dtype=np.float32).reshape(-1, len(self.obs_mean))
        x = (x - self.obs_mean) / self.obs_std
        with self._torch.no_grad():
            return self._net(self._torch.from_numpy(x)).numpy()

    def choose(self, first_obs: NDArray) -> NDArray[np.int64]:
        """Index into :data:`VARIANTS` for each first observation."""
        return np.argmax(self.scores(first_obs), axis=1)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style ``(action, state)`` for one observation or a batch."""
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape[-1] != len(self.obs_mean) or obs.ndim > 2:
            raise PolicyFileError(
                f"observation of shape {obs.shape} does not fit this selector ({self.hand}, "
                f"{len(self.obs_mean)} entries); use the selector of the env's hand"
            )
        batch = obs.reshape(-1, obs.shape[-1])
        actions = np.empty((len(batch), self._nu), dtype=np.float32)
        for i, o in enumerate(batch):
            if o[self._time] == 0 or i not in self._chosen:
                self._chosen[i] = int(self.choose(o)[0])
            actions[i] = self._controllers[self._chosen[i]](o)
        return actions.reshape(*obs.shape[:-1], -1), state

    def save(self, path: str | os.PathLike) -> Path:
        """Write the selector to ``path`` (a torch file of tensors and plain values)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._torch.save(
            {
                "format": "semgrasp-env variant selector 1",
                "hand": self.hand,
                "hidden": self.hidden,
                "variants": [list(v) for v in VARIANTS],
                "state_dict": self._net.state_dict(),
                "obs_mean": self._torch.from_numpy(self.obs_mean),
                "obs_std": self._torch.from_numpy(self.obs_std),
                "metadata": json.dumps(self.metadata),
            },
            path,
        )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> VariantSelector:
        """Read a selector written by :meth:`save` (tensors only: no code is unpickled).

        Raises:
            PolicyFileError: Missing, unreadable or not a selector, or made for other
                variants than this version's :data:`VARIANTS`.
        """
        import pickle

        import torch

        path = Path(path)
        try:
            saved = torch.load(path, weights_only=True)
        except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise PolicyFileError(f"cannot read the selector {path}: {first}") from None
        if not isinstance(saved, dict) or saved.get("format") != "semgrasp-env variant selector 1":
            raise PolicyFileError(f"{path} is not a variant selector (VariantSelector.save)")
        if [tuple(v) for v in saved["variants"]] != [tuple(v) for v in VARIANTS]:
            raise PolicyFileError(f"{path} was made for other variants than this version's")
        return cls(
            saved["hand"], saved["state_dict"], saved["obs_mean"].numpy(),
            saved["obs_std"].numpy(), hidden=saved["hidden"],
            metadata=json.loads(saved["metadata"]),
        )  # fmt: skip


class SelectorFit(NamedTuple):
    """What :func:`fit_selector` returns.

    Attributes:
        selector: The student, with the weights of its best epoch on the validation split.
        val_success: Share of validation references its chosen variant lifts, per check.
        best_epoch: The epoch kept.
    """

    selector: VariantSelector
    val_success: tuple[float, ...]
    best_epoch: int


def fit_selector(
    hand: str,
    train_obs: NDArray,
    train_labels: NDArray,
    val_obs: NDArray,
    val_labels: NDArray,
    *,
    seed: int = 0,
    epochs: int = 300,
    hidden: int = 128,
    check_every: int = 5,
) -> SelectorFit:
    """Regress the student on search labels; keep the epoch that lifts most on validation.

    Args:
        hand: "mano" or "shadow".
        train_obs: First observations of the training references (N, obs).
        train_labels: Their :func:`search_variants` verdicts (N, len(VARIANTS)).
        val_obs: First observations of the validation references (M, obs).
        val_labels: Their verdicts (M, len(VARIANTS)), to choose the epoch.
        seed: Torch seed (initial weights, batches, dropout).
        epochs: Passes over the training set (AdamW, lr 1e-3, weight decay 1e-2, batch 64,
            binary cross-entropy per variant).
        hidden: Width of the two hidden layers.
        check_every: Epochs between validation checks.
    """
    import torch

    train_obs, val_obs = np.asarray(train_obs, np.float32), np.asarray(val_obs, np.float32)
    train_labels = np.asarray(train_labels, np.float32)
    val_labels = np.asarray(val_labels, bool)
    for name, obs, lab in (("train", train_obs, train_labels), ("val", val_obs, val_labels)):
        if obs.ndim != 2 or lab.shape != (len(obs), len(VARIANTS)):
            raise ConfigError(
                f"{name}: observations {obs.shape} and labels {lab.shape} do not match "
                f"(want (N, obs) and (N, {len(VARIANTS)}))"
            )
    mean, std = train_obs.mean(0), train_obs.std(0) + 1e-6
    torch.manual_seed(seed)
    net = _network(train_obs.shape[1], len(VARIANTS), hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-2)
    x = torch.from_numpy((train_obs - mean) / std)
    y = torch.from_numpy(train_labels)
    xv = torch.from_numpy((val_obs - mean) / std)
    gen = torch.Generator().manual_seed(seed)
    history, best = [], (-1.0, None, 0)
    for epoch in range(1, epochs + 1):
        net.train()
        order = torch.randperm(len(x), generator=gen)
        for b in range(0, len(x), 64):
            idx = order[b : b + 64]
            loss = torch.nn.functional.binary_cross_entropy_with_logits(net(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
        if epoch % check_every == 0:
            net.eval()
            with torch.no_grad():
                picked = net(xv).argmax(1).numpy()
            rate = float(val_labels[np.arange(len(picked)), picked].mean())
            history.append(rate)
            if rate > best[0]:
                best = (rate, {k: v.clone() for k, v in net.state_dict().items()}, epoch)
    if best[1] is None:
        raise ConfigError(f"epochs ({epochs}) < check_every ({check_every}): nothing checked")
    selector = VariantSelector(hand, best[1], mean, std, hidden=hidden,
                               metadata={"seed": seed, "best_epoch": best[2],
                                         "val_success": best[0]})  # fmt: skip
    return SelectorFit(selector, tuple(history), best[2])


def chosen_labels(labels: NDArray, choice: Sequence[int]) -> NDArray[np.bool_]:
    """The verdict of the chosen variant per reference (a lookup in search labels)."""
    labels = np.asarray(labels, bool)
    return labels[np.arange(len(labels)), np.asarray(choice)]


#: File names in a :func:`distil` output folder.
SELECTOR_FILE = "selector.pt"
RECORD_FILE = "selector.json"


def distil(
    hand: str,
    grasps: str | os.PathLike,
    eval_grasps: str | os.PathLike,
    out: str | os.PathLike,
    *,
    seed: int = 0,
    epochs: int = 300,
    workers: int = 1,
    progress: bool = True,
) -> SelectorFit:
    """Search the variants on ``grasps`` and ``eval_grasps``, fit the student, write it.

    Writes ``OUT/selector.pt`` (:meth:`VariantSelector.save`), ``OUT/selector.json`` (the
    record: inputs with their sha256, the ``validation`` rates of the scripted controller, of
    the best single variant, of the union of the variants and of the student, the epoch
    kept, wall times) and the search labels under ``OUT/search/`` (a rerun resumes them).

    Args:
        hand: "mano" or "shadow".
        grasps: Training references (file).
        eval_grasps: Validation references (file): chooses the epoch; never the test split.
        out: Output folder.
        seed: Seed of the student's fit.
        epochs: Passes of the fit.
        workers: Processes for the search.
        progress: Show tqdm bars.
    """
    import hashlib
    import time

    from semgrasp_env.policies.environment import load_grasp_set

    out = Path(out)
    files = {"train": Path(grasps), "val": Path(eval_grasps)}
    labels, obs = {}, {}
    start = time.perf_counter()
    for split, path in files.items():
        grasp_set = load_grasp_set(path, hand)  # read once for the search and the resets
        labels[split] = search_variants(grasp_set, hand, cache_dir=out / "search" / split,
                                        workers=workers, progress=progress)  # fmt: skip
        obs[split] = first_observations(grasp_set, hand)
    search_s = time.perf_counter() - start
    fit = fit_selector(hand, obs["train"], labels["train"], obs["val"], labels["val"],
                       seed=seed, epochs=epochs)  # fmt: skip
    val = labels["val"]
    record = {
        "hand": hand,
        "seed": seed,
        "epochs": epochs,
        "best_epoch": fit.best_epoch,
        "grasps": {
            k: {
                "path": str(p),
                "sha256": hashlib.sha256(p.read_bytes()).hexdigest(),
                "references": len(labels[k]),
            }
            for k, p in files.items()
        },
        "validation": {
            "scripted": float(val[:, SCRIPTED_VARIANT].mean()),
            "best_single_variant": float(val.mean(0).max()),
            "union_of_variants": float(val.any(1).mean()),
            "selector": fit.selector.metadata["val_success"],
        },
        "search_s": round(search_s, 1),
        "fit_s": round(time.perf_counter() - start - search_s, 1),
    }
    fit.selector.metadata.update(record)
    fit.selector.save(out / SELECTOR_FILE)
    (out / RECORD_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return fit
