"""Fault handling of bringup: configuration checks before anything starts, run locks (so parallel runs
never share a ROS domain or a bag), and the fault monitor that ends a run when a node dies, hangs or
fails.

What happens (see README, "Faults and shutdown"):
- a configuration mistake (parameter file, command-line override, node or core key, an unreachable
  starting posture, an unknown controller) stops bringup before any process starts, with one message
  naming the key, the value and what was expected; exit code 2, no child, no bag;
- a node that dies (its process exits before it reported) is noticed by bringup at once;
- a node that hangs is noticed by the nodes waiting for its output: after `tick_timeout` wall seconds
  without an input of their tick they publish a "stalled" fault naming the missing topics and their
  publishers; bringup follows these claims to the node that claims nothing itself (the hung one);
- a stage that cannot compute its tick (numerical failure) publishes a "failed" fault; the plant's own
  numerical failure (NumericalFailure/PlantError) ends the run through the normal end handshake;
- on a fault bringup publishes /humanoid_gait/stop with "abort": every node reports at once, the
  recorder drains what the live nodes report and finalises the bag, bringup ends every process (a
  hung or dead one is SIGKILLed), writes the summary and exits 1 naming the node;
- an observer (the visualizer) that dies or stalls is named and the run goes on;
- the recorder's "resource" fault (a full disk) stops the plant at the next tick boundary;
- where the run writes (bag directory, bag, summary) is checked before anything starts.
- a foreign node publishing or subscribing on one of the run's topics (IntrusionWatch, from the ROS
  graph) is named in the summary; with --on-intrusion fail (the default) the run is aborted at once.
  Whatever it sends is ignored anyway: every message of the run is signed (humanoid_gait.nodes.auth).
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import random
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any, Protocol

from humanoid_gait.config import ConfigError, brief, check_tested_body, load_config, read_yaml_file
from humanoid_gait.control.parameters import load_run_config
from humanoid_gait.nodes.contract import CONTROLLER, PLANT, RECORDER, TOPIC, VISUALIZER, ros_name
from humanoid_gait.topics import BRINGUP, LIVE
from humanoid_gait.nodes.parameters import NODE_PARAMETERS, split_parameters
from humanoid_gait.sim import build_model, build_stages, build_switcher

STALL_GRACE = 1.0          # wall s without a new stall claim before deciding who holds up the loop
ABORT_DEADLINE = 15.0      # wall s for the reports and the bag after an abort, then children are ended
END_GRACE = 10.0           # wall s beyond three drain_timeouts for the end reports
OBSERVERS = frozenset({VISUALIZER})   # nodes that only watch the loop: their death or stall never ends a run
LOCK_DIR = Path(tempfile.gettempdir())
_HELD_LOCKS: dict[str, int] = {}


# --- configuration checks (before any process starts) -----------------------------------------------
def config_error(text: str) -> ConfigError:
    return ConfigError(text)


def check_parameter_files(files: list, node_names: list[str]) -> None:
    """Every parameter file exists, is YAML, and holds `<node or /**>: ros__parameters: {...}` sections
    for nodes of the graph only."""
    known = set(node_names)
    for f in files:
        doc = read_yaml_file(f)
        if not isinstance(doc, dict):
            raise config_error(f"parameter file {f}: expected sections '<node>: ros__parameters: {{...}}', "
                               f"got a {type(doc).__name__}")
        for section, body in doc.items():
            name = str(section).removeprefix("/**/").lstrip("/")     # /**/node: in any namespace
            if section not in ("/**", "**") and name not in known:
                raise config_error(f"parameter file {f}: section {brief(section)} is no node of the graph "
                                   f"(expected /** or one of {', '.join(sorted(known))})")
            if not isinstance(body, dict) or set(body) != {"ros__parameters"} \
                    or not isinstance(body["ros__parameters"], (dict, type(None))):
                raise config_error(f"parameter file {f}: section {brief(section)}: expected "
                                   f"'ros__parameters: {{key: value, ...}}', got {brief(body)}")


def check_walker_config(path) -> None:
    """--walker-config: an existing, readable, non-empty parameter file with ros__parameters sections
    (read by the one loader, humanoid_gait.config.read_yaml_file)."""
    if path is None:
        return
    if not Path(path).exists():
        raise config_error(f"--walker-config {path}: the file does not exist")
    if not Path(path).is_file():
        raise config_error(f"--walker-config {path}: not a regular file")
    load_config(path)


def validate_plan(plan) -> None:
    """Every node's resolved parameters: node parameters (type, range, unknown keys), the core config
    with its overrides (load_config) and the stages built from it (starting posture, controller spec).
    A body outside the tested range (config.check_tested_body) is refused unless --allow-untested.
    Normalises the node parameters in place. Raises ConfigError (or the
    core's StartPostureError) with one message."""
    rt_priority = getattr(plan.args, "rt_priority", None)
    if rt_priority is not None and not plan.tuned:
        raise config_error(f"--rt-priority {rt_priority}: applies with the real-time tuning only "
                           f"(--real-time or --rt-tuning)")
    if rt_priority is not None and not 0 <= rt_priority <= 99:
        raise config_error(f"--rt-priority {rt_priority}: expected 0 (normal scheduling) or a SCHED_FIFO "
                           f"priority 1..99")
    if getattr(plan.args, "no_low_latency", False) and not plan.tuned:
        raise config_error("--no-low-latency: applies with the real-time tuning only (--real-time or --rt-tuning)")
    checked: dict[str, dict] = {}
    for node in plan.node_names:
        params = plan.parameters[node]
        node_params, core = split_parameters(params)
        params.update(node_params)
        walker = node_params.get("walker_config") or None
        if walker and not Path(walker).is_file():
            raise config_error(f"walker_config = {walker!r}: expected an existing parameter file")
        spec = node_params.get("controller", "")
        if spec == "external":                      # the user's node brings its own law
            spec = ""
        key = json.dumps([walker, sorted(core.items()), spec], default=str)
        if key not in checked:
            cfg = load_run_config(walker, overrides=core, controller=spec or None)
            if not getattr(plan.args, "allow_untested", False):
                check_tested_body(cfg)
            stages = build_stages(cfg, controller=spec or None)   # posture, controller
            checked[key] = cfg
        else:
            cfg, stages = checked[key], None
        if node == CONTROLLER:
            # every law the run may switch to (simulation.switch, switch_laws, --switch) is built before
            # tick 0: build them now
            requested = [r.text() for r in getattr(plan, "switches", [])]
            scheduled = [s for s in str(cfg["simulation"]["switch"]).split(",") if s.strip()] + requested
            extra = [s.strip() for s in str(node_params.get("switch_laws", "")).split(",") if s.strip()]
            model = stages.model if stages is not None else build_model(cfg)
            initial = stages.controller if stages is not None else (spec or None)
            build_switcher(cfg, model, initial, scheduled, extra)


# --- resources: where the run writes (before any process starts) -------------------------------------
DEFAULT_BAG_DIR = "bags"      # the one bag directory bringup creates when it is missing


def _probe_writable(directory: Path) -> str:
    """'' if a file can be created in `directory`, else why not (a real probe: as root, permission bits
    say nothing, and a read-only mount shows only when writing)."""
    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".humanoid_gait-probe-"):
            pass
    except OSError as error:
        return error.strerror or str(error)
    return ""


def check_existing_bag(plan) -> None:
    """An existing bag (or a partial one) is refused unless --overwrite, which deletes it now (a failed
    run must not leave the old file named as its own). After claim_bag: a bag another run is writing
    is named as that run's."""
    for path in (Path(plan.bag_path), Path(str(plan.bag_path) + ".part")):
        if path.exists() and not getattr(plan.args, "overwrite", False):
            raise config_error(f"bag {path} exists: pass another --run-name, or --overwrite to replace it")
        if path.exists():
            try:
                path.unlink()
            except OSError as error:
                raise config_error(f"bag {path}: cannot replace it ({error.strerror})") from None


def check_destinations(plan) -> None:
    """The bag directory exists (only the default bags/ is created), is a directory and writable; the bag
    path is no directory; the summary path is no directory and its directory is writable. Raises
    ConfigError naming the path."""
    args = plan.args
    if plan.record:
        bag_dir = Path(plan.bag_dir)
        option = f"--bag-dir {args.bag_dir}"
        if not bag_dir.exists():
            if args.bag_dir != DEFAULT_BAG_DIR:
                raise config_error(f"{option}: the directory does not exist")
            try:
                bag_dir.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                raise config_error(f"{option}: cannot create the directory ({error.strerror})") from None
        if not bag_dir.is_dir():
            raise config_error(f"{option}: not a directory")
        why = _probe_writable(bag_dir)
        if why:
            raise config_error(f"{option}: cannot write into the directory ({why})")
        for path in (Path(plan.bag_path), Path(str(plan.bag_path) + ".part")):
            if path.is_dir():
                raise config_error(f"bag {path}: is a directory (pass another --run-name)")
    summary = plan.summary_path
    if summary is not None:
        summary = Path(summary)
        if summary.is_dir():
            raise config_error(f"--summary-json {summary}: is a directory")
        parent = summary.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent            # the directories still to be created go below this one
        why = "not a directory" if not parent.is_dir() else _probe_writable(parent)
        if why:
            raise config_error(f"summary {summary}: cannot write into {parent} ({why})")


# --- run locks: one ROS domain and one bag per run on this machine ------------------------------------
def _lock(name: str, note: str) -> str | None:
    """Take the advisory lock `name` for the life of this process: None when taken (or already ours),
    else what its holder wrote into it."""
    if name in _HELD_LOCKS:
        return None
    path = LOCK_DIR / f"humanoid_gait-{name}.lock"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return None                     # cannot lock (permissions): do not block the run on it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        holder = ""
        try:
            holder = os.pread(fd, 512, 0).decode(errors="replace").strip()
        finally:
            os.close(fd)
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return holder or "another humanoid_gait run"
        return None
    os.ftruncate(fd, 0)
    os.pwrite(fd, note.encode(), 0)
    _HELD_LOCKS[name] = fd
    return None


def run_note(run_name: str) -> str:
    return f"humanoid_gait run {run_name} (bringup pid {os.getpid()})"


# RTPS default port mapping (DDS-RTPS 2.x, 9.6.1.1; Fast DDS's defaults): a participant p of domain d
# uses PB + DG d + {0, 1} (multicast) and PB + DG d + {10, 11} + PG p (unicast)
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN, UNICAST_OFFSET = 7400, 250, 2, 10
DOMAIN_PARTICIPANTS = 32        # participants per domain whose ports must be free (a run has at most 10)
DEFAULT_EPHEMERAL = (32768, 60999)


def domain_ports(domain_id: int) -> tuple[int, int]:
    """(lowest, highest) UDP port of the domain's first DOMAIN_PARTICIPANTS participants."""
    low = PORT_BASE + DOMAIN_GAIN * domain_id
    return low, low + UNICAST_OFFSET + 1 + PARTICIPANT_GAIN * (DOMAIN_PARTICIPANTS - 1)


def ephemeral_ports() -> tuple[int, int]:
    """The host's ephemeral port range (Linux: /proc/sys/net/ipv4/ip_local_port_range): the kernel hands
    these to any socket, so a domain whose ports lie there can find them taken."""
    try:
        low, high = (int(x) for x in Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
        return low, high
    except (OSError, ValueError):
        return DEFAULT_EPHEMERAL


def valid_domain_ids() -> list[int]:
    """Domain ids whose ports fit in 16 bits and miss the ephemeral range: with Linux's default
    32768-60999, 0..101 and 215..232 (the ROS 2 documentation's ranges)."""
    low, high = ephemeral_ports()
    out = []
    for d in range(0, 1000):
        first, last = domain_ports(d)
        if last > 65535:
            break
        if last < low or first > high:
            out.append(d)
    return out


def _ranges(ids: list[int]) -> str:
    spans, start = [], None
    for i, d in enumerate(ids):
        if start is None:
            start = d
        if i + 1 == len(ids) or ids[i + 1] != d + 1:
            spans.append(f"{start}..{d}" if d != start else str(d))
            start = None
    return " or ".join(spans)


def check_domain_id(domain_id, source: str = "--domain-id") -> int:
    """`domain_id` if it is a usable ROS domain id on this host (valid_domain_ids), else ConfigError
    naming `source` and the usable ranges."""
    if isinstance(domain_id, bool) or not isinstance(domain_id, int):
        raise config_error(f"{source} {domain_id!r}: expected a whole number (a ROS domain id)")
    valid = valid_domain_ids()
    if domain_id in valid:
        return domain_id
    first, last = domain_ports(domain_id) if domain_id >= 0 else (None, None)
    if domain_id < 0:
        why = "a ROS domain id is a whole number >= 0"
    elif last > 65535:
        why = f"its ports would end at {last}, beyond 65535 (the RTPS port mapping)"
    else:
        low, high = ephemeral_ports()
        why = (f"its ports {first}-{last} collide with this host's ephemeral ports {low}-{high}, which the "
               f"kernel hands to any socket")
    raise config_error(f"{source} {domain_id}: {why}; use {_ranges(valid)}")


def default_domain_id() -> int:
    """The ROS convention, for bringup and replay alike: ROS_DOMAIN_ID from the environment, else 0."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise config_error(f"ROS_DOMAIN_ID = {text!r}: expected a whole number (a ROS domain id)") from None
    return check_domain_id(value, "ROS_DOMAIN_ID =")


def domain_in_use(domain_id: int) -> bool:
    """Whether some DDS participant already holds the first unicast discovery port of the domain
    (RTPS port mapping: 7400 + 250 d + 10 for participant 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("0.0.0.0", 7400 + 250 * domain_id + 10))
        except OSError:
            return True
    return False


def claim_domain(domain_id: int, note: str, namespace: str = "/") -> None:
    """Lock (domain, namespace) for this run: two graphs in one domain are refused unless their
    namespaces differ (every topic of a run, the handshake's too, is in its namespace)."""
    key = f"domain-{domain_id}" if namespace in ("", "/") else \
        f"domain-{domain_id}-ns-{hashlib.sha1(namespace.encode()).hexdigest()[:12]}"
    holder = _lock(key, note)
    if holder is not None:
        where = f"ROS domain {domain_id}" + (f", namespace {namespace}," if key != f"domain-{domain_id}" else "")
        raise config_error(f"{where} is in use by {holder}; two graphs in one domain and namespace "
                           f"would mix their messages: pass another --domain-id (or --domain-id auto), "
                           f"or another namespace (--ros-args -r __ns:=/name)")


def claim_free_domain(note: str = "") -> int:
    """A random domain in 1..101 (valid with the default port mapping; 0, the common default, avoided)
    that no participant on this host uses and no other bringup holds (locked for this process's life)."""
    note = note or f"humanoid_gait bringup pid {os.getpid()}"
    candidates = random.sample(range(1, 102), 101)
    for domain in candidates:
        if not domain_in_use(domain) and _lock(f"domain-{domain}", note) is None:
            return domain
    return candidates[0]


def claim_bag(bag_path: Path, note: str) -> None:
    digest = hashlib.sha1(str(Path(bag_path).resolve()).encode()).hexdigest()[:16]
    holder = _lock(f"bag-{digest}", note)
    if holder is not None:
        raise config_error(f"bag {bag_path} is being written by {holder}: pass another --run-name")


# --- the fault monitor ------------------------------------------------------------------------------
def describe_exit(code: int) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def process_state(pid: int) -> str:
    """'stopped' (SIGSTOP, traced), 'zombie', 'running', ... from /proc, '' if unknown."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return ""
    return {"T": "stopped", "t": "stopped (traced)", "Z": "zombie", "D": "in uninterruptible I/O",
            "R": "running", "S": "sleeping"}.get(state, state)


class SupervisorView(Protocol):
    """What the fault monitor uses of bringup's Supervisor."""
    plan: Any                                  # the RunPlan: node names, parameters, log directory
    children: dict[str, subprocess.Popen]      # node name -> its process (none composed)
    reports: dict[str, dict]                   # node name -> its end report
    faults: "FaultMonitor"                     # (IntrusionWatch aborts through it)

    def say(self, text: str) -> None: ...              # one progress line
    def record_failure(self, text: str) -> None: ...   # the run's failure, if it has none yet
    def publish_stop(self, body: dict) -> None: ...    # on /humanoid_gait/stop
    def request_stop(self, reason: str) -> None: ...   # stop the plant at the next tick boundary
    def finish(self) -> None: ...                      # end the run now


class FaultMonitor:
    """Part of bringup's Supervisor: follows /humanoid_gait/fault, child processes and deadlines."""

    def __init__(self, sup: SupervisorView):
        self.sup = sup
        self.lost: set[str] = set()          # dead or hung nodes: they will not report
        self.faults: list[dict] = []         # every fault message (bounded), for the summary
        self.failures: dict[str, str] = {}   # node -> why it could not go on
        self.observers: dict[str, str] = {}  # observer -> what went wrong with it (the run went on)
        self.stalls: dict[str, dict] = {}
        self.last_claim = None             # when the latest stall claim came in
        self.aborted = ""
        self.abort_deadline = None
        self.plant_report_at = None

    # inputs
    def on_fault(self, body: dict) -> None:
        """A verified fault message (bringup's control_callback drops anything else)."""
        node, kind = str(body.get("node", "?")), body.get("kind")
        if kind == "stalled" and not {"waiting_for", "publishers", "tick"} <= set(body):
            raise ValueError("a stall without its tick, topics and publishers")
        if len(self.faults) < 100:
            self.faults.append(body)
        if kind == "stalled":
            self.stalls[node] = body
            # the decision waits until no new claim has come in for STALL_GRACE: a waiting node whose
            # watchdog fires late must not look like the one that holds up the loop
            self.last_claim = time.monotonic()
            self.sup.say(f"{node} waits for {', '.join(body['waiting_for'])} of tick {body['tick']} "
                          f"(from {', '.join(body['publishers'])}) for {body.get('waited_s')} s")
        elif kind == "resumed":
            self.stalls.pop(node, None)
            if not self.stalls:
                self.last_claim = None
        elif kind == "failed":
            self.fail(node, str(body.get("message", "failed")))
            self.abort(f"{node} failed")
        elif kind == "resource":             # e.g. the recorder's disk is full: end at a tick boundary
            self.fail(node, body.get("message", "out of a resource"))
            self.sup.request_stop(f"{node}: {body.get('message', 'out of a resource')}")

    def on_report(self, body: dict) -> None:
        node = body.get("node")
        if body.get("failure"):
            self.fail(node, body["failure"])
        if node == PLANT and self.plant_report_at is None:
            self.plant_report_at = time.monotonic()

    def fail(self, node: str, text: str) -> None:
        if node in self.failures:
            return
        self.failures[node] = text
        self.sup.record_failure(f"{node}: {text}")
        self.sup.say(f"FAULT {node}: {text}")

    # decisions, from the supervisor's heartbeat
    def check(self, now_wall: float) -> None:
        now = time.monotonic()
        sup = self.sup
        for name, proc in sup.children.items():
            if name not in self.lost and proc.poll() is not None and name not in sup.reports:
                self.lost.add(name)
                log = sup.plan.log_dir / f"{name}.log"
                if name in OBSERVERS:        # it only watched: the run goes on without it
                    self.observer_fault(name, f"process (pid {proc.pid}) {describe_exit(proc.returncode)} "
                                              f"during the run (log {log}); the run went on without it")
                    continue
                self.fail(name, f"process (pid {proc.pid}) {describe_exit(proc.returncode)} during the run "
                                f"(log {log})")
                self.abort(f"{name} died")
        if self.stalls and not self.aborted and now - self.last_claim >= STALL_GRACE:
            self._decide_stall()
        if self.aborted and self.finished():
            sup.finish()
        if self.abort_deadline is not None and now > self.abort_deadline:
            sup.say(f"no complete end {ABORT_DEADLINE:g} s after the abort: ending the processes")
            sup.finish()
        if sup.plan.record and self.plant_report_at is not None and not self.aborted:
            # the visualizer may drain first (its own drain_timeout), then the recorder
            # (the recorder waits up to 2 x drain_timeout for an observer's report, then drains)
            limit = 3 * float(sup.plan.parameters.get(RECORDER, {}).get("drain_timeout", NODE_PARAMETERS["drain_timeout"])) + END_GRACE
            if now - self.plant_report_at > limit:
                missing = sorted(set(sup.plan.node_names) - set(sup.reports) - self.lost)
                states = ", ".join(f"{n} {self._state(n)}".strip() for n in missing)
                self.fail(missing[0] if missing else "bringup",
                          f"no end report {limit:g} s after the plant's (from: {states})")
                sup.finish()

    def finished(self) -> bool:
        """Every node that can still report has, and the recorder (if it lives) has finalised; once the
        recorder has reported, an observer that has not is not waited for (the recorder gave up on it)."""
        return self.needed_reports() <= set(self.sup.reports)

    def needed_reports(self) -> set[str]:
        needed = set(self.sup.plan.node_names) - self.lost
        if RECORDER in self.sup.reports:
            needed -= OBSERVERS
        return needed

    def observer_fault(self, node: str, text: str) -> None:
        """An observer died or stalled: said and summarised; the run goes on."""
        if node not in self.observers:
            self.observers[node] = text
            self.sup.say(f"observer {node}: {text}")

    def note_unreported_observers(self) -> None:
        """At the end: an observer that never reported (stopped, hung) is named."""
        for name in sorted(OBSERVERS & set(self.sup.plan.node_names) - set(self.sup.reports) - self.lost):
            self.observer_fault(name, f"no end report {self._state(name)}".strip()
                                      + "; the run went on without it")

    def _state(self, node: str) -> str:
        proc = self.sup.children.get(node)
        if proc is None:
            return ""
        state = process_state(proc.pid)
        return f"(pid {proc.pid}{', ' + state if state else ''})"

    def _decide_stall(self) -> None:
        """Follow the claims 'I wait for topic X of publisher P' to the node that claims nothing: it holds
        up the loop (hung, or stuck in a callback) and is ended (SIGKILL). If every blamed node claims
        too, a message was lost (a cycle of waits): the run is aborted with every node alive."""
        timeout = float(self.sup.plan.parameters.get(PLANT, {}).get("tick_timeout", NODE_PARAMETERS["tick_timeout"]))
        claims = {n: set(b.get("publishers", [])) for n, b in self.stalls.items()}
        culprits = sorted({p for blamed in claims.values() for p in blamed if p not in claims})
        if not culprits:
            waits = "; ".join(f"{n} waits for {', '.join(b.get('waiting_for', []))} of tick {b.get('tick')}"
                              for n, b in sorted(self.stalls.items()))
            self.fail("bringup", f"the loop is deadlocked, every waiting node waits for another "
                                 f"(a message was lost?): {waits}")
            self.abort("deadlock")
            return
        for culprit in culprits:
            noticed = sorted(n for n, blamed in claims.items() if culprit in blamed)
            topics = sorted({t for n in noticed for t in self.stalls[n].get("waiting_for", ())
                             if t not in TOPIC or TOPIC[t].publisher == culprit})
            tick = min(int(self.stalls[n].get("tick", 0)) for n in noticed)
            detail = self._state(culprit)
            self.fail(culprit, f"stopped responding{' ' + detail if detail else ''}: no {', '.join(topics)} "
                               f"for tick {tick} within tick_timeout = {timeout:g} s (noticed by {', '.join(noticed)})")
            proc = self.sup.children.get(culprit)
            if proc is not None and proc.poll() is None:
                self.sup.say(f"killing hung {culprit} (pid {proc.pid})")
                proc.kill()                  # SIGKILL: a hung (or SIGSTOPped) process cannot exit by itself
            self.lost.add(culprit)
        self.abort(f"{', '.join(culprits)} hung")

    def abort(self, reason: str) -> None:
        """Ask every node to end now (the plant mid-tick too) and the recorder to finalise the bag with
        what the live nodes report."""
        first = not self.aborted
        self.aborted = self.aborted or reason
        body = {"reason": self.aborted, "abort": True, "lost": sorted(self.lost)}
        self.sup.publish_stop(body)
        if first:
            self.abort_deadline = time.monotonic() + ABORT_DEADLINE
            self.sup.say(f"aborting the run: {reason}")

    def summary(self) -> dict[str, Any]:
        return {"faults": self.faults, "lost": sorted(self.lost), "node_failures": self.failures,
                "observer_faults": self.observers}


# --- foreign nodes on the run's topics -----------------------------------------------------------------
class IntrusionWatch:
    """Part of bringup's Supervisor: polls the ROS graph for publishers and subscriptions on the run's
    topics (the topic table's data, visualizer and handshake topics) of nodes that are not the run's
    own (by node name and namespace). Each is named once (say, summary); under `mode` "fail" the first
    one aborts the run.

    An endpoint is seen before the name of its node arrives (rmw's _NODE_NAME_UNKNOWN_): it is the
    run's if its participant (the first 12 bytes of its GID) holds one of the run's named endpoints,
    else it is foreign once it has stayed nameless for UNNAMED_GRACE s (a bare DDS participant)."""

    UNNAMED = "_NODE_NAME_UNKNOWN_"
    UNNAMED_GRACE = 20.0         # wall s

    def __init__(self, sup: SupervisorView, node, own_nodes, mode: str):
        self.sup, self.node, self.mode = sup, node, mode
        # the run's nodes live in bringup's namespace; its topics under their resolved names (remaps)
        namespace = node.get_namespace()
        self.own = {(name, namespace) for name in (*own_nodes, BRINGUP, LIVE)}
        self.topics = {name: node.resolve_topic_name(ros_name(name)) for name in TOPIC}
        self.intruders: list[dict] = []
        self._seen: set[tuple] = set()
        self._unnamed_since: dict[bytes, float] = {}

    def check(self) -> None:
        endpoints = [(name, kind, info) for name in self.topics.values()
                     for kind, infos in (("publisher", self.node.get_publishers_info_by_topic(name)),
                                         ("subscriber", self.node.get_subscriptions_info_by_topic(name)))
                     for info in infos]
        own_participants = {bytes(info.endpoint_gid[:12]) for _, _, info in endpoints
                            if (info.node_name, info.node_namespace) in self.own}
        now = time.monotonic()
        unnamed_since, self._unnamed_since = self._unnamed_since, {}
        for topic, kind, info in endpoints:
            if (info.node_name, info.node_namespace) in self.own:
                continue
            if info.node_name == self.UNNAMED:
                if bytes(info.endpoint_gid[:12]) in own_participants:
                    continue
                # nameless since it was last seen nameless without a break (a run's process stopped
                # beyond the lease is rediscovered nameless again: its grace starts anew)
                gid = bytes(info.endpoint_gid)
                first = self._unnamed_since[gid] = unnamed_since.get(gid, now)
                if now - first < self.UNNAMED_GRACE:
                    continue
            self._found(info, topic, kind)

    def _found(self, info, topic: str, kind: str) -> None:
        key = (info.node_name, info.node_namespace, topic, kind)
        if key in self._seen:
            return
        self._seen.add(key)
        namespace = info.node_namespace.rstrip("/")
        found = {"node": info.node_name, "namespace": info.node_namespace, "topic": topic, "kind": kind,
                 "gid": ".".join(f"{b:02x}" for b in info.endpoint_gid)}
        self.intruders.append(found)
        text = f"foreign {kind} {namespace}/{info.node_name} on {topic}"
        self.sup.say(f"INTRUSION: {text}" + ("" if self.mode == "fail" else " (--on-intrusion warn: going on; "
                                                                          "its messages are ignored)"))
        if self.mode == "fail":
            self.sup.record_failure(f"intrusion: {text}")
            self.sup.faults.abort(f"intruder {namespace}/{info.node_name}")

    def summary(self) -> dict:
        return {"intruders": self.intruders, "on_intrusion": self.mode}


# --- ending child processes -------------------------------------------------------------------------
def end_processes(procs: dict[str, subprocess.Popen], grace: float, say=None) -> list[str]:
    """End child processes by PID: SIGINT to each, `grace` s for all of them to exit, then SIGKILL for
    any still running (`say` is told which). Returns the names of the killed ones."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    killed = []
    for name, proc in procs.items():
        try:
            proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            if say is not None:
                say(f"{name} (pid {proc.pid}) did not exit in {grace} s: killing it")
            proc.kill()
            proc.wait()
            killed.append(name)
    return killed
