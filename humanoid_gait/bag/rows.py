"""A recorded run (.mcap) as the per-tick arrays humanoid_gait.analysis works on (like
`humanoid_gait.sim.Record.rows`), plus the run's configuration, read from the bag alone.

    run = read_run("bags/run.mcap")          # BagRun: rows, cfg, model, controller, run report
    compute_metrics(run.rows, run.model.params.total_mass, run.model.params.gravity,
                    last_run_complete=run.last_run_complete)

Rows (N ticks, matched by tick number; a tick is kept when its joint state, phase and key points are
in the bag): `tick`, `t` (the plant's t, s, from the arrays' header), `phase` (/gait/phase), `q`, `qd`
(/joint_states), `qdd` (/plant/joint_accel), `u` (/control/command_accel), `torques` (the applied
effort, /plant/applied_effort), `reactions` (/plant/reactions; labels in `BagRun.reaction_labels`),
`ground` (N, 2, 10) = [fx fy fz mx my mz copx copy copz contact] for left, right (force and moment
about the CoP from /plant/ground_wrench/<side>, CoP from /plant/ground_cop; zeros when the foot is
not in contact, as the in-process runner records it), `points`, `point_velocities` (N, 6, 3)
(/plant/key_points), `ref_p`, `ref_v` (N, 9) in the layout O1 xyz, heel xyz, G1 xyz with NaN where
the phase prescribes nothing (the reference's per-phase labels: 9 in SS, 7 in DS), `ref_dt` (N,)
(its header), `loop_error` (N,) (/plant/loop_error), `contact` (N, 2, 12) (/plant/contact: the rows of
dynamics.contact.FIELDS per foot, NaN off the ground). Rows whose topic is missing from the bag are
left out (the analysis skips their metrics).

Configuration: the recorder writes the resolved core config as MCAP metadata "humanoid_gait"
(`config` YAML, `controller` spec) and the plant's and controller's end-of-run reports as
"humanoid_gait.run". A bag without them is analysed with the default config (a warning says so).
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from rosbags.typesys import Stores, get_typestore

from .. import topics as T
from ..config import ConfigError, flatten, load_config, parse_yaml
from ..control.parameters import load_run_config
from ..sim import build_model
from .reader import BagError, partial_read, raw_messages, summary_counts
from .reader import read_metadata as read_metadata_records
from .writer import METADATA_NAME, RUN_METADATA_NAME

REF_LABELS = T.REFERENCE_SS_LAYOUT.dims[1]      # the single-support labels hold every reference value
JOINTS, PHASE, KEY_POINTS = T.JOINT_STATES.name, T.GAIT_PHASE.name, T.KEY_POINT_STATES.name
GROUND_WRENCH = {foot: topic.name for foot, topic in T.GROUND_WRENCH.items()}
COP = T.GROUND_COP.name
STAMPED = {T.JOINT_STATES.name, T.APPLIED_EFFORT.name}        # JointState: (position, velocity, effort)
# the topics the rows are read from
TOPICS = (JOINTS, PHASE, KEY_POINTS, T.JOINT_ACCEL.name, T.COMMAND_ACCEL.name, T.APPLIED_EFFORT.name,
          T.REACTIONS.name, *GROUND_WRENCH.values(), COP, T.GAIT_REFERENCE.name, T.LOOP_ERROR.name,
          T.CONTACT.name, T.ACTIVE_LAW.name, T.PLANT_CONTRACT.name)


class BagConfigWarning(UserWarning):
    """The bag carries no (usable) configuration metadata: defaults are used."""


@dataclass
class BagRun:
    path: Path
    rows: dict
    cfg: dict
    controller: str = ""
    reaction_labels: tuple = ()
    laws: tuple = ()                                 # the run's control laws (row "law" indexes them)
    metadata: dict = field(default_factory=dict)     # the "humanoid_gait" record (strings)
    run: dict = field(default_factory=dict)          # the "humanoid_gait.run" record, JSON-decoded
    counts: dict = field(default_factory=dict)       # messages per topic in the bag
    notes: list = field(default_factory=list)        # what was missing or guessed
    config_from_bag: bool = False
    damage: str = ""                                 # of a damaged bag: how much was read, what is wrong
    read: int = 0                                    # messages read (of the rows' topics)
    _model: object = None

    @property
    def model(self):
        if self._model is None:
            self._model = build_model(self.cfg)
        return self._model

    @property
    def n_ticks(self) -> int:
        return len(self.rows.get("t", ()))

    @property
    def stop_reason(self) -> str:
        return str(self.run.get(T.PLANT, {}).get("stop_reason", ""))

    @property
    def reported_failure(self) -> str:
        """Why the run failed, as it recorded it: a node's failure in the end-of-run reports (the plant's
        numerical failure), an abort or stall as the plant's stop reason, else the run's summary JSON
        beside the bag ("failure"); "" for a run that ended well or whose end was not recorded."""
        for node in (T.PLANT, T.CONTROLLER):
            if self.run.get(node, {}).get("failure"):
                return str(self.run[node]["failure"])
        if self.stop_reason.startswith(("aborted", "stalled")):
            return self.stop_reason
        summary = summary_beside(self.path)
        if summary and not summary.get("ok", True) and summary.get("failure"):
            return str(summary["failure"])
        return ""

    @property
    def failure(self) -> str:
        """reported_failure, else, for a damaged recording without the run's end (a recorder killed
        mid-way), that the recording ends early."""
        if self.reported_failure:
            return self.reported_failure
        if self.damage and not self.run:
            return f"the recording ends early ({self.damage})"
        return ""

    @property
    def end_mark(self) -> tuple[float, int, str] | None:
        """(t [s], tick, why) of the last tick a failed run recorded whole; None for a run that ended well."""
        why = self.failure
        if not why or not self.n_ticks:
            return None
        return float(self.rows["t"][-1]), int(self.rows["tick"][-1]), why

    @property
    def last_run_complete(self) -> bool:
        """Whether the last phase run ended inside the recording: a run for N gait cycles ends at the
        switch into the start phase (as the in-process runner); any other end cuts a phase short."""
        return self.stop_reason.endswith("gait cycles")

    @property
    def label(self) -> str:
        return f"{self.path.stem} ({self.controller or '?'})"


# --- metadata -----------------------------------------------------------------------------------------
def summary_beside(path: str | Path) -> dict | None:
    """bringup's summary JSON of the bag (<run>.summary.json beside <run>.mcap or <run>.mcap.part), or
    None (none there, or unreadable)."""
    path = Path(path)
    name = path.name.removesuffix(".part").removesuffix(".mcap")
    try:
        summary = json.loads((path.parent / f"{name}.summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """{name: {key: value}} of the bag's MCAP metadata records (of a damaged file: those before the
    damage; humanoid_gait.bag.reader.read_metadata)."""
    return read_metadata_records(path)[0]


def bag_config(path: str | Path) -> tuple[dict, dict, dict, list[str]]:
    """(config, "humanoid_gait" metadata, run reports, notes). The config is the bag's own, validated
    by humanoid_gait.config.load_config; without it, the defaults (with a BagConfigWarning)."""
    notes: list[str] = []
    try:
        meta, problems = read_metadata_records(path)
    except Exception as error:           # a damaged file: no metadata, data may still read
        meta, problems = {}, [f"unreadable ({error})"]
    if problems and METADATA_NAME not in meta:
        notes.append(f"metadata: {'; '.join(problems)}")
    info = meta.get(METADATA_NAME, {})
    run = {}
    for name, text in meta.get(RUN_METADATA_NAME, {}).items():
        try:
            run[name] = json.loads(text)
        except ValueError:
            notes.append(f"run metadata {name!r} is not JSON")
    cfg = None
    if "config" in info:
        try:
            stored = parse_yaml(info["config"], f"{path}: the config metadata")
            try:
                cfg = load_run_config(overrides=flatten(stored), controller=info.get("controller") or None)
            except Exception as error:    # written by another version: use it as it is
                notes.append(f"bag config does not validate against this version ({error}); used as stored")
                cfg = stored
        except ConfigError as error:
            notes.append(f"bag config is not usable YAML: {error}")
    if cfg is None:
        message = (f"{path}: no '{METADATA_NAME}' config metadata in the bag; analysing with the default "
                   "config/walker.yaml (mass, height, ... may not be the run's)")
        warnings.warn(message, BagConfigWarning, stacklevel=2)
        notes.append(message)
        cfg = load_config()
    return cfg, info, run, notes


# --- messages -----------------------------------------------------------------------------------------
def _array(msg) -> tuple[int, float, np.ndarray, tuple[tuple[str, ...], ...], np.ndarray]:
    """(tick, t, payload shaped by the layout, labels per dim, header) of a decoded Float64MultiArray."""
    data = np.asarray(msg.data, dtype=np.float64)
    offset = int(msg.layout.data_offset)
    shape = tuple(int(d.size) for d in msg.layout.dim)
    payload = data[offset:]
    labels = tuple(tuple(d.label.split(",")) if d.label else () for d in msg.layout.dim)
    return int(data[0]), float(data[1]), payload.reshape(shape) if shape else payload, labels, data[:offset]


def _stamp_tick(stamp, period_ns: int) -> int:
    return int(round((stamp.sec * 1_000_000_000 + stamp.nanosec) / period_ns))


def padded(labels, values) -> np.ndarray:
    """A reference vector with `labels` into the 9-layout of REF_LABELS (NaN elsewhere)."""
    out = np.full(len(REF_LABELS), np.nan)
    for label, value in zip(labels, values):
        if label in REF_LABELS:
            out[REF_LABELS.index(label)] = value
    return out


def message_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic from the bag's summary (no decoding); {} when it has none (a damaged file)."""
    return {t: n for t, n in (summary_counts(path) or {}).items() if n}


def read_run(path: str | Path, progress: Callable[[int, int], None] | None = None,
             tick_period: float | None = None) -> BagRun:
    """The bag as per-tick arrays and its configuration; progress(done, total) per message read.

    The bag is read with humanoid_gait.bag.reader (BagError if it is no bag or holds nothing readable);
    of a damaged one (truncated, a corrupt chunk) what is readable is used: the ticks whose messages
    are all there (`BagRun.damage` says how much was read, a note too)."""

    path = Path(path)
    cfg, info, run, notes = bag_config(path)
    # a namespaced or remapped run records under the resolved names (the recorder's "topic_names")
    try:
        recorded_as = {t: str(r) for t, r in json.loads(info.get("topic_names", "") or "{}").items()}
    except (ValueError, AttributeError):
        recorded_as = {}
        notes.append("metadata topic_names is not a JSON object; the table's names are read")
    table_name = {recorded_as.get(t, t): t for t in TOPICS}
    raw, check = raw_messages(path, list(table_name))
    stated = summary_counts(path)
    if stated is not None:
        stated = {table_name.get(t, t): n for t, n in stated.items()}
    damage = "" if check.ok else partial_read(
        check, None if stated is None else sum(stated.get(t, 0) for t in TOPICS))
    if damage:
        notes.insert(0, f"damaged bag: {damage}")
    if tick_period is None:
        tick_period = float(info.get("tick_period", cfg.get("simulation", {}).get("dt", 0.01)))
    period_ns = int(round(tick_period * 1e9))
    counts = {t: n for t, n in stated.items() if n} if stated is not None else \
        {table_name.get(t, t): n for t, n in check.counts.items()}
    total = len(raw)

    typestore = get_typestore(Stores.ROS2_JAZZY)
    by: dict[str, dict[int, object]] = {t: {} for t in TOPICS}
    reaction_labels: tuple = ()
    done = undecodable = 0
    for record in raw:
        topic = table_name.get(record.topic, record.topic)
        try:
            msg = typestore.deserialize_cdr(record.data, record.type_name)
        except Exception:
            undecodable += 1
            continue
        if topic in STAMPED:
            tick = _stamp_tick(msg.header.stamp, period_ns)
            value = (np.asarray(msg.position, float), np.asarray(msg.velocity, float),
                     np.asarray(msg.effort, float))
        elif topic in GROUND_WRENCH.values():
            tick = _stamp_tick(msg.header.stamp, period_ns)
            f, m = msg.wrench.force, msg.wrench.torque
            value = np.array([f.x, f.y, f.z, m.x, m.y, m.z])
        else:
            tick, t, payload, labels, header = _array(msg)
            value = (t, payload, labels, header)
            if topic == T.REACTIONS.name and not reaction_labels and labels:
                reaction_labels = labels[0]
        if tick in by[topic]:
            notes.append(f"{topic}: tick {tick} twice in the bag (the first kept)")
        else:
            by[topic][tick] = value
        done += 1
        if progress is not None:
            progress(done, total)
    if undecodable:
        notes.append(f"{undecodable} messages did not decode (left out)")

    for required in (JOINTS, PHASE, KEY_POINTS):
        if not by[required]:
            raise BagError(f"{path}: no {required} messages; not a humanoid_gait run bag")
    ticks = sorted(set(by[JOINTS]) & set(by[PHASE]) & set(by[KEY_POINTS]))
    if ticks and not damage:
        # a run that ended inside its last tick (a numerical failure, an abort) has that tick's early
        # messages (joint state, phase) but not those of the stages after the failure: end the rows
        # at the last tick every recorded per-tick topic has
        dense = [t for t in TOPICS if by[t] and t not in GROUND_WRENCH.values()]
        last = len(ticks)
        while last > 0 and not all(ticks[last - 1] in by[t] for t in dense):
            last -= 1
        if last < len(ticks):
            notes.append(f"the last {len(ticks) - last} ticks (from tick {ticks[last]}) are not wholly "
                         f"recorded (the run ended inside them); left out")
            ticks = ticks[:last]
    if damage:
        # a damaged bag: keep the ticks whose every per-tick message (and ground wrench in contact) was read
        dense = [t for t in TOPICS if by[t] and t not in GROUND_WRENCH.values() and t != T.ACTIVE_LAW.name]
        whole = [k for k in ticks if all(k in by[t] for t in dense) and all(
            k in by[GROUND_WRENCH[foot]]
            for j, foot in enumerate(T.FEET) if by[COP]
            and np.isfinite(by[COP][k][1][j]).all())]
        if len(whole) < len(ticks):
            notes.append(f"{len(ticks) - len(whole)} ticks not wholly read were left out")
        ticks = whole
    dropped = len(by[JOINTS]) - len(ticks)
    if dropped:
        notes.append(f"{dropped} ticks with a joint state but no phase or key points were left out")
    rows: dict[str, np.ndarray] = {}
    rows["tick"] = np.array(ticks, dtype=int)
    rows["t"] = np.array([by[KEY_POINTS][k][0] for k in ticks])
    rows["phase"] = np.array([int(by[PHASE][k][1].reshape(-1)[0]) for k in ticks])
    rows["q"] = np.array([by[JOINTS][k][0] for k in ticks])
    rows["qd"] = np.array([by[JOINTS][k][1] for k in ticks])
    rows["points"] = np.array([by[KEY_POINTS][k][1][0] for k in ticks])
    rows["point_velocities"] = np.array([by[KEY_POINTS][k][1][1] for k in ticks])

    def complete(topic: str) -> bool:
        have = by[topic]
        if not have:
            notes.append(f"{topic}: not in the bag")
            return False
        lost = [k for k in ticks if k not in have]
        if lost:
            notes.append(f"{topic}: {len(lost)} of {len(ticks)} ticks missing (first {lost[0]}); left out")
            return False
        return True

    def vector(topic: str) -> np.ndarray:
        return np.array([np.asarray(by[topic][k][1], float).reshape(-1) for k in ticks])

    if complete(T.JOINT_ACCEL.name):
        rows["qdd"] = vector(T.JOINT_ACCEL.name)
    if complete(T.COMMAND_ACCEL.name):
        rows["u"] = vector(T.COMMAND_ACCEL.name)
    if complete(T.APPLIED_EFFORT.name):
        rows["torques"] = np.array([by[T.APPLIED_EFFORT.name][k][2] for k in ticks])
    if complete(T.REACTIONS.name):
        rows["reactions"] = vector(T.REACTIONS.name)
    if complete(T.LOOP_ERROR.name):
        rows["loop_error"] = vector(T.LOOP_ERROR.name)[:, 0]
    if complete(T.GAIT_REFERENCE.name):
        ref = [by[T.GAIT_REFERENCE.name][k] for k in ticks]
        rows["ref_p"] = np.array([padded(r[2][1], r[1][0]) for r in ref])
        rows["ref_v"] = np.array([padded(r[2][1], r[1][1]) for r in ref])
        rows["ref_dt"] = np.array([float(r[3][3]) if len(r[3]) > 3 else np.nan for r in ref])
    if by[T.ACTIVE_LAW.name] and complete(T.ACTIVE_LAW.name):
        rows["law"] = vector(T.ACTIVE_LAW.name)[:, 0].astype(int)
    if by[T.PLANT_CONTRACT.name] and complete(T.PLANT_CONTRACT.name):     # the contract monitor's figures
        contract = vector(T.PLANT_CONTRACT.name)
        rows["accel_residual"], rows["loop_violation"] = contract[:, 0], contract[:, 1]
    if by[T.CONTACT.name] and complete(T.CONTACT.name):
        rows["contact"] = vector(T.CONTACT.name).reshape(len(ticks), *T.CONTACT.layout.shape)
    if by[COP] and complete(COP):
        ground = np.zeros((len(ticks), 2, 10))
        for i, k in enumerate(ticks):
            cop = by[COP][k][1]
            for j, foot in enumerate(T.FEET):
                wrench = by[GROUND_WRENCH[foot]].get(k)
                if wrench is not None:
                    ground[i, j, :6] = wrench
                    ground[i, j, 6:9] = cop[j]
                    ground[i, j, 9] = 1.0
        rows["ground"] = ground

    controller = str(info.get("controller", "")) or str(run.get(T.CONTROLLER, {}).get("controller", ""))
    reported = run.get(T.CONTROLLER, {}).get("controller")
    laws = tuple(str(n) for n in run.get(T.CONTROLLER, {}).get("laws", ()) or ())
    return BagRun(path=path, rows=rows, cfg=cfg, controller=str(reported or controller), laws=laws,
                  reaction_labels=tuple(reaction_labels), metadata=info, run=run, counts=counts,
                  notes=notes, config_from_bag="config" in info, damage=damage, read=check.messages)


def rows_from_bag(path: str | Path, progress=None) -> dict:
    """Only the per-tick arrays of read_run."""
    return read_run(path, progress).rows
