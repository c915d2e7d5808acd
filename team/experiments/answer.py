"""Asking a finished run's memories about a scene (``robot-team query``).

A run directory (from ``learn``, ``live``, ``rerun`` or ``sweep``) holds each robot's
memory file and ``result.json``. :func:`load_run` reads them back into a
:class:`team.team.Team` whose robots carry the saved memories (every file read with the
memory loader's strict checks) and whose living robots are those alive at the end of the
run, so that a query is answered by :meth:`Team.query`, as the run's own held-out queries
were (``team.experiments.queries``): every living robot's best node by
:meth:`memory.GrowingNeuralGas.match`, the team's answer the robot whose best node is
nearest.

A query is one image (PNG or JPEG of any size, decoded to RGB and preprocessed by
``sim.simulation.preprocess``, the function that made the dataset frames: grey, then
``cv2.INTER_AREA`` to 80x60) or a dataset directory, whose frames (every ``stride``-th
of each robot of the run's team, :class:`team.experiments.queries.QuerySet`) are the
queries; for those, :func:`answer_dataset` sums up per area who answered, the share
recognised (the answering node's dominant source is the robot that patrols the area, as
in ``queries``) and the RMS distance.

Distances: ``sq_distance`` is the squared Euclidean distance between the 4800-d frame
and the node, in [0, 1] pixel units; ``rms`` is ``sqrt(sq_distance / 4800)``, the RMS
pixel difference (as ``GrowingNeuralGas.quantization_error``); over several queries,
``sqrt(mean(sq_distance) / 4800)``, as the runs' ``queries.*.rms``.

matplotlib is imported inside the picture functions only.
"""

from __future__ import annotations

import json
import os
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from common.errors import InputError, SchemaError
from common.files import write_figure
from common.frames import FRAME_DIM, FRAME_SHAPE
from memory import load_memory
from sim.config import ALL_ROBOT_AREAS
from sim.dataset import MANIFEST, DatasetError, open_dataset
from sim.features import DEFAULT_FEATURE, dataset_features, get_feature
from sim.simulation import preprocess, to_float
from team.answers import DEFAULT_PERCENTILE, familiar
from team.experiments.queries import QUERY_STRIDE, QuerySet, own_inputs, thresholds
from team.team import QueryAnswers, Team, TeamConfig, source_name

# The ``format`` of a run's result.json: team.experiments.runner.RESULT_FORMAT, not
# imported from there because that module imports matplotlib and scipy (its figures).
RESULT_FORMAT = "robot-team-result"
MAX_IMAGE_BYTES = 1 << 28            # a query image file larger than this is refused
_MAGIC = {b"\x89PNG\r\n\x1a\n": "PNG", b"\xff\xd8\xff": "JPEG"}
_FRAME_ASPECT = FRAME_SHAPE[1] / FRAME_SHAPE[0]


class AnswerError(InputError):
    """A run directory or a query that cannot be used; the message says how to fix it."""


# ------------------------------------------------------------------ the run's memories


@dataclass
class RunMemories:
    """A finished run read back: its result, its config and a team holding its memories.

    ``team.living`` are the robots alive at the end of the run (all of them for a run
    without events); only they answer. Every robot's memory was loaded and checked."""

    path: Path
    result: dict
    config: TeamConfig
    team: Team

    @property
    def feature(self):
        """The feature the run's memories learned (:mod:`sim.features`)."""
        return get_feature(self.config.feature)

    def vectors(self, frames: np.ndarray) -> np.ndarray:
        """uint8 grey frames [n, 60, 80] as the vectors the memories learned: float32 [n, dim]."""
        if self.feature.name == DEFAULT_FEATURE:
            return to_float(frames)
        return self.feature.transform(frames)

    def node_image(self, robot, node: int) -> np.ndarray | None:
        """float32 (4800,) a node as a picture: its vector for pixels; for another feature,
        the nearest training frame of the run's dataset (None when the dataset is not where
        the run recorded it)."""
        if self.feature.name == DEFAULT_FEATURE:
            return robot.memory.weights_[node]
        training = self._training()
        if training is None:
            return None
        pixels, vectors = training
        w = robot.memory.weights_[node].astype(np.float64)
        d = np.einsum("ij,ij->i", vectors - w, vectors - w)
        return pixels[int(np.argmin(d))]

    def _training(self):
        if not hasattr(self, "_training_cache"):
            self._training_cache = None
            recorded = self.result.get("dataset")
            try:
                ds = open_dataset(recorded["path"]) if isinstance(recorded, dict) else None
            except (DatasetError, KeyError, TypeError, OSError):
                ds = None
            if ds is not None and ds.identity == recorded.get("manifest_sha256"):
                robots = [r for r in self.config.team if r in ds.robots]
                vectors = dataset_features(ds, self.feature, robots)
                self._training_cache = (np.vstack([to_float(ds.load(r)["frames"]) for r in robots]),
                                        np.vstack([vectors[r] for r in robots]).astype(np.float64))
        return self._training_cache

    def own_inputs(self) -> dict | None:
        """Each sighted robot's own training inputs (:func:`team.experiments.queries.own_inputs`)
        from the run's dataset, or None when the dataset is not where the run recorded it."""
        recorded = self.result.get("dataset")
        try:
            ds = open_dataset(recorded["path"]) if isinstance(recorded, dict) else None
        except (DatasetError, KeyError, TypeError, OSError):
            ds = None
        if ds is None or ds.identity != recorded.get("manifest_sha256"):
            return None
        robots = list(self.config.team)
        vectors = None if self.feature.name == DEFAULT_FEATURE else dataset_features(ds, self.feature, robots)
        return own_inputs(self.config, {r: ds.load(r)["frames"] for r in robots}, vectors)

    def thresholds(self, percentile: float | None = None) -> tuple:
        """The living robots' familiarity thresholds and how they were had: (``{name:
        threshold}``, text), or (None, why not). The run's recorded ones when it measured the
        verdict at ``percentile`` (or ``percentile`` is None); else calibrated now on the run's
        dataset at ``percentile`` (default :data:`team.answers.DEFAULT_PERCENTILE`)."""
        fam = (self.result.get("queries") or {}).get("familiarity") if isinstance(self.result.get("queries"),
                                                                                  dict) else None
        if isinstance(fam, dict) and (percentile is None or percentile == fam.get("percentile")):
            limits = fam.get("thresholds")
            if isinstance(limits, dict) and all(isinstance(limits.get(r.name), (int, float))
                                                for r in self.team.living):
                return ({r.name: float(limits[r.name]) for r in self.team.living},
                        f"the {fam['percentile']:g}th percentile of each robot's own training distances, as the run "
                        f"recorded it")
        p = DEFAULT_PERCENTILE if percentile is None else percentile
        inputs = self.own_inputs()
        if inputs is None:
            return None, ("the run's dataset is not where it recorded it, so the thresholds cannot be calibrated "
                          "on its robots' own training inputs")
        return (thresholds(self.team.living, inputs, p),
                f"the {p:g}th percentile of each robot's own training distances (calibrated on the run's dataset)")

    @property
    def dead(self) -> list:
        """Robots of the run that were not alive at its end (they do not answer)."""
        return [r for r in self.team.robots if not r.active]

    def area(self, robot) -> str | None:
        """The robot's area as its run recorded it (an imported dataset's own name), else the campus's."""
        if robot.blind:
            return None
        recorded = {r.get("id"): r.get("area") for r in self.result.get("robots", []) if isinstance(r, dict)}
        return recorded.get(robot.id) or ALL_ROBOT_AREAS.get(robot.id)


def _rerun_fix(run_dir: Path) -> str:
    return f"repeat the run with 'robot-team rerun {run_dir} --out NEW_DIR', or give another run directory"


def _damaged_fix() -> str:
    return "the run's result.json is damaged or edited; give an intact run directory, or run the experiment again"


def read_result(run_dir: Path) -> dict:
    path = run_dir / "result.json"
    if not run_dir.exists():
        raise AnswerError(f"the run directory {run_dir} does not exist: give a directory written by "
                          f"'robot-team learn', 'live', 'rerun' or 'sweep'")
    if not run_dir.is_dir():
        raise AnswerError(f"{run_dir} is a file, not a run directory: give a directory written by "
                          f"'robot-team learn', 'live', 'rerun' or 'sweep'")
    if not path.exists():
        hint = ""
        if (run_dir / "robot-team.json").exists() and (run_dir / "runs").is_dir():
            hint = f" (it is the output of a sweep: give one of its runs, {run_dir / 'runs'}/<name>)"
        raise AnswerError(f"{run_dir} has no result.json: it is not a complete run directory{hint}; give a "
                          f"directory written by 'robot-team learn', 'live', 'rerun' or 'sweep'")
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode) or st.st_size > 1 << 28:
        raise AnswerError(f"{path} is not a run's result (not a regular file, or too large): {_damaged_fix()}")
    try:
        result = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise AnswerError(f"{path} is not valid JSON ({exc}): {_damaged_fix()}") from None
    if not isinstance(result, dict) or result.get("format") != RESULT_FORMAT:
        raise AnswerError(f"{path} is not the result of a run of this program (its format is not "
                          f"{RESULT_FORMAT!r}): give a directory written by 'robot-team learn', 'live', 'rerun' "
                          f"or 'sweep'")
    return result


def _alive(result: dict, path: Path, members: tuple) -> dict:
    """{robot name: (alive at the end of the run, round of its death or None)}, from
    result.json's robots (``alive`` is there for runs with events; otherwise all are)."""
    entries = result.get("robots")
    names = [source_name(r) for r in members]
    if (not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries)
            or [e.get("name") for e in entries] != names):
        raise SchemaError(f"{path}: robots must list the run's robots {', '.join(names)} in order (from its "
                          f"config)")
    alive = {}
    for k, e in enumerate(entries):
        value, died = e.get("alive", True), e.get("died_round")
        if not isinstance(value, bool):
            raise SchemaError(f"{path}: robots[{k}].alive must be true or false, got {value!r}")
        if died is not None and (not isinstance(died, int) or isinstance(died, bool)):
            raise SchemaError(f"{path}: robots[{k}].died_round must be a round number or null, got {died!r}")
        alive[e["name"]] = (value, died)
    if not any(a for a, _ in alive.values()):
        raise SchemaError(f"{path}: no robot is alive at the end of the run, so none can answer")
    return alive


def load_run(run_dir) -> RunMemories:
    """Read a complete run directory: result.json and every robot's memory file.

    Raises:
        AnswerError (an InputError): no such directory, no result.json or one that is
            not a run's result (its config or robots list damaged), a memory file that
            is missing, damaged (every check of :func:`memory.load_memory_arrays`,
            dimension 4800 included) or not this run's (other sources or owner).
    """
    run_dir = Path(run_dir)
    result = read_result(run_dir)
    path = run_dir / "result.json"
    try:
        config = TeamConfig.from_dict(result.get("config"), where=f"{path}: config")
        alive = _alive(result, path, config.members)
    except InputError as exc:  # SchemaError, TeamConfigError: the document names the key
        raise AnswerError(f"{exc}: {_damaged_fix()}") from None
    team = Team(config, read_back=True)  # its fresh memories are replaced by the run's, just below
    present = sorted(p.name for p in run_dir.glob("robot*_memory.npz"))
    for robot in team.robots:
        file = run_dir / f"{robot.name}_memory.npz"
        if not file.exists():
            what = ("it has no memory files at all" if not present
                    else f"it has {', '.join(present)} only")
            raise AnswerError(f"{file} is missing: result.json lists {robot.name}, but {what}; "
                              f"{_rerun_fix(run_dir)}")
        if not file.is_file():  # never read a device or a pipe: it could block
            raise AnswerError(f"{file} is not a regular file (a directory, device or pipe): {_rerun_fix(run_dir)}")
        try:
            memory = load_memory(file, dim=config.dim)
        except InputError as exc:  # memory.MemoryFileError: names the file and the problem
            raise AnswerError(f"{exc}: {_rerun_fix(run_dir)}") from None
        own = _memory_own(file)
        if memory.sources != robot.sources:
            raise AnswerError(f"{file} is not a memory of this run (its sources are {', '.join(memory.sources)}; "
                              f"the run's are {', '.join(robot.sources)}): {_rerun_fix(run_dir)}")
        if own != robot.own:
            raise AnswerError(f"{file} is {own or 'the blind robot'}'s memory, not {robot.name}'s: "
                              f"{_rerun_fix(run_dir)}")
        robot.memory = memory
        robot.active, robot.died_round = alive[robot.name]
    return RunMemories(run_dir, result, config, team)


def _memory_own(file: Path) -> str:
    """The ``own`` source stored in a memory file (read after the loader has checked it:
    ``load_memory`` does not keep it)."""
    with np.load(file, allow_pickle=False) as z:
        return str(z["own"][()])


# ------------------------------------------------------------------ query images


def _decode_quietly(data: bytes) -> tuple[np.ndarray | None, str]:
    """cv2.imdecode to BGR, with what the decoders print on standard error (libpng
    writes its complaints there) captured instead of shown: (image or None, messages)."""
    sys.stderr.flush()
    with tempfile.TemporaryFile() as captured:
        saved = os.dup(2)
        try:
            os.dup2(captured.fileno(), 2)
            try:
                image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            except cv2.error as exc:   # a header beyond OpenCV's pixel limit (a decompression bomb), and such
                image = None
                os.write(2, f"{str(exc).strip().splitlines()[-1]}\n".encode())
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        messages = captured.read().decode("utf-8", "replace")
    return image, messages


def _first_message(messages: str) -> str:
    """The decoder's own complaint (``libpng error: ...``), else OpenCV's warning text."""
    lines = [line.strip() for line in messages.splitlines() if line.strip()]
    plain = [line for line in lines if not line.startswith("[")]
    if plain:
        return plain[0]
    # "[ WARN:0@0.070] global grfmt_png.cpp:792 readFromStreamOrBuffer PNG input buffer is incomplete"
    return lines[0].split("] ", 1)[-1].split(" ", 3)[-1] if lines else ""


@dataclass(frozen=True)
class QueryImage:
    """A query image: the file, its format and size, and the preprocessed frame."""

    path: Path
    kind: str                 # "PNG" or "JPEG"
    size: tuple               # (width, height) of the image as stored
    frame: np.ndarray         # uint8 FRAME_SHAPE grey, as the dataset frames
    decoder_said: str = ""    # what the decoder complained of while still giving an image

    @property
    def squashed(self) -> bool:
        """Whether the image's aspect ratio differs from the frames' 4:3 (it is squashed to it)."""
        w, h = self.size
        return abs((w / h) / _FRAME_ASPECT - 1.0) > 0.01


def read_image(path) -> QueryImage:
    """A PNG or JPEG file of any size, decoded to RGB and preprocessed as the dataset
    frames are (``sim.simulation.preprocess``). An alpha channel is dropped; a grey
    image is read as RGB with equal channels (the same grey). A file the decoder cannot
    decode is refused; one it decodes with a complaint (a JPEG with a damaged segment,
    say) is kept, with the complaint in ``decoder_said``."""
    path = Path(path)
    fix = "give a PNG or JPEG image, or a dataset directory"
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise AnswerError(f"the query {path} does not exist: {fix}") from None
    if not stat.S_ISREG(st.st_mode):
        raise AnswerError(f"the query {path} is not a regular file (a device or pipe): {fix}")
    if st.st_size == 0:
        raise AnswerError(f"the query {path} is an empty file, not an image: {fix}")
    if st.st_size > MAX_IMAGE_BYTES:
        raise AnswerError(f"the query {path} is over {MAX_IMAGE_BYTES >> 20} MiB: give a smaller PNG or JPEG image")
    data = path.read_bytes()
    kind = next((k for magic, k in _MAGIC.items() if data.startswith(magic)), None)
    if kind is None:
        raise AnswerError(f"the query {path} is not a PNG or JPEG image (its contents are neither, whatever "
                          f"its name): {fix}")
    bgr, messages = _decode_quietly(data)
    if bgr is None and "CV_IO_MAX_IMAGE_PIXELS" in messages:
        limit = int(os.environ.get("OPENCV_IO_MAX_IMAGE_PIXELS", 1 << 30))
        raise AnswerError(f"the query {path} is a {kind} whose header claims more than {limit / 1e6:.0f} megapixels, "
                          f"more than is decoded (OPENCV_IO_MAX_IMAGE_PIXELS): give a smaller image")
    if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.size == 0:
        said = _first_message(messages)
        raise AnswerError(f"the query {path} is a damaged {kind} file that cannot be decoded"
                          f"{f' ({said})' if said else ''}: {fix}")
    height, width = bgr.shape[:2]
    if width < FRAME_SHAPE[1] or height < FRAME_SHAPE[0]:
        raise AnswerError(f"the query {path} is a {kind} of {width}x{height}, smaller than the robots' "
                          f"{FRAME_SHAPE[1]}x{FRAME_SHAPE[0]} frames (it would be enlarged, with detail invented): "
                          f"give an image at least {FRAME_SHAPE[1]}x{FRAME_SHAPE[0]}")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)  # preprocess takes RGB, as the cameras render it
    return QueryImage(path, kind, (int(rgb.shape[1]), int(rgb.shape[0])), preprocess(rgb),
                      decoder_said=_first_message(messages))


# ------------------------------------------------------------------ answering


def answer_frames(run: RunMemories, frames: np.ndarray, rule: str | None = None) -> QueryAnswers:
    """The living robots' answers to query vectors (n, dim): frames (n, 4800) in [0, 1], or
    the run's feature's vectors (:meth:`RunMemories.vectors`): ``Team.query``, the team's
    answer by ``rule`` (default: the run's own)."""
    frames = np.asarray(frames)
    dim = run.config.dim
    if frames.ndim != 2 or frames.shape[1] != dim:
        what = (f"{FRAME_DIM} pixels ({FRAME_SHAPE[1]}x{FRAME_SHAPE[0]} grey)" if run.feature.name == DEFAULT_FEATURE
                else f"{dim} values of the feature {run.feature.name}")
        raise AnswerError(f"query frames of shape {list(frames.shape[1:])} cannot be matched against memories "
                          f"of {what}: give frames of that size")
    return run.team.query(frames, rule)


def rms(sq_distance, dim: int = FRAME_DIM) -> np.ndarray:
    """RMS difference per pixel (or component of a feature) of squared distances (as
    quantization_error, per query)."""
    return np.sqrt(np.asarray(sq_distance, dtype=np.float64) / dim)


@dataclass(frozen=True)
class RobotAnswer:
    """One robot's best node for a query."""

    robot: str
    area: str | None          # the area it patrols, None for the blind robot
    node: int
    sq_distance: float
    rms: float
    dominant: str             # the node's dominant provenance source
    provenance: dict          # {source: weight} of the node, every source
    vector: np.ndarray        # float32 (dim,) the node's reference vector (4800 pixels, or a feature's)


@dataclass(frozen=True)
class ImageAnswer:
    """What the run's living robots answer to one image; ``answer`` is the team's."""

    image: QueryImage
    robots: tuple             # RobotAnswer per living robot, in team order
    answer: int               # index into robots: the robot that answers (by the rule)
    dead: tuple               # (robot name, died round or None) of robots that do not answer
    rule: str = "nearest"     # the answer rule (team.answers)
    node: int = -1            # the node the answering robot answers with (its best node under nearest)
    sq_distance: float = float("nan")
    rms: float = float("nan")
    source: str = ""          # that node's dominant source
    messages: int = 0         # messages the query cost under the rule
    familiar: bool | None = None   # within the answering robot's threshold; None: no thresholds at hand
    threshold: float | None = None  # the answering robot's threshold (squared distance)
    calibration: str = ""     # how the thresholds were had, or why there are none

    @property
    def best(self) -> RobotAnswer:
        return self.robots[self.answer]


def answer_image(run: RunMemories, image: QueryImage, rule: str | None = None,
                 percentile: float | None = None) -> ImageAnswer:
    """Every living robot's best node for the image, the team's answer by ``rule``
    (``Team.query``) and its familiarity verdict (:meth:`RunMemories.thresholds`)."""
    ans = answer_frames(run, run.vectors(image.frame[None]), rule)
    robots = []
    for j, robot in enumerate(run.team.living):
        node = int(ans.node[0, j])
        prov = robot.memory.provenance_[node]
        robots.append(RobotAnswer(robot=robot.name, area=run.area(robot), node=node,
                                  sq_distance=float(ans.sq_distance[0, j]),
                                  rms=float(rms(ans.sq_distance[0, j], run.config.dim)),
                                  dominant=str(ans.source[0, j]),
                                  provenance={s: float(w) for s, w in zip(robot.sources, prov)},
                                  vector=robot.memory.weights_[node]))
    dead = tuple((r.name, r.died_round) for r in run.dead)
    limits, how = run.thresholds(percentile)
    j = int(ans.answer[0])
    sq = float(ans.answer_sq[0])
    verdict = threshold = None
    if limits is not None:
        threshold = limits[ans.robots[j]]
        verdict = bool(familiar(ans.answer_sq, ans.answer, [limits[name] for name in ans.robots])[0])
    return ImageAnswer(image, tuple(robots), j, dead, rule=ans.rule, node=int(ans.answer_node[0]), sq_distance=sq,
                       rms=float(rms(sq, run.config.dim)), source=str(ans.answer_source[0]),
                       messages=int(ans.messages[0]), familiar=verdict, threshold=threshold, calibration=how)


@dataclass(frozen=True)
class AreaSummary:
    """The team's answers to one area's query frames."""

    area: str
    queries: int
    answered_by: dict         # {robot name: queries the team answered through it}, every living robot
    recognised: int           # answers whose node's dominant source is the area's robot
    rms: float                # sqrt(mean squared distance / 4800) over the area's answers
    sample: int               # index (into the query set) of the area's query of median distance

    @property
    def recognised_share(self) -> float:
        return self.recognised / self.queries


@dataclass(frozen=True)
class DatasetAnswer:
    """The team's answers to the frames of a query dataset, and their summary per area."""

    queries: QuerySet
    answers: QueryAnswers
    frame_index: np.ndarray   # int64 [n]: each query's frame number in its robot's stream
    areas: tuple              # AreaSummary per area, in team order
    total: AreaSummary        # over every query (``sample`` is -1)
    training: bool            # the dataset is the one the run learned from (not held out)
    dead: tuple

    def recognised(self) -> np.ndarray:
        """bool [n]: the answering node's dominant source is the robot that patrols the query's area."""
        return self.answers.answering_source() == self.queries.truth


def _summary(area: str, sel: np.ndarray, ans: QueryAnswers, hit: np.ndarray, d2: np.ndarray,
             sample: int, dim: int = FRAME_DIM) -> AreaSummary:
    counts = np.bincount(ans.answer[sel], minlength=len(ans.robots))
    return AreaSummary(area=area, queries=int(sel.sum()),
                       answered_by={name: int(c) for name, c in zip(ans.robots, counts)},
                       recognised=int(hit[sel].sum()), rms=float(np.sqrt(d2[sel].mean() / dim)),
                       sample=sample)


def open_query_dataset(path):
    """The dataset directory given as a query (``sim.dataset.open_dataset``, which checks
    its manifest whole); a directory without a manifest is named as a wrong query."""
    path = Path(path)
    if path.is_dir() and not (path / MANIFEST).exists():
        raise AnswerError(f"the query {path} is a directory but not a dataset (it has no {MANIFEST}): give a PNG "
                          f"or JPEG image, or a dataset directory written by 'robot-team dataset'")
    return open_dataset(path)


def answer_dataset(run: RunMemories, ds, stride: int = QUERY_STRIDE, rule: str | None = None) -> DatasetAnswer:
    """Every ``stride``-th frame of each robot of the run's team in dataset ``ds``
    (a ``sim.dataset.Dataset``, whose frames are checked as it loads them: checksum,
    shape, dtype), answered by the living robots and summed up per area."""
    team = run.config.team
    missing = [r for r in team if r not in ds.robots]
    if missing:
        raise AnswerError(f"the query dataset {ds.path} has no robot {missing[0]} (it has robots "
                          f"{','.join(map(str, ds.robots))}; the run's team is {','.join(map(str, team))}): "
                          f"record one with 'robot-team dataset --robots {','.join(map(str, team))}'")
    queries = QuerySet(ds, team, stride, feature=run.config.feature)
    ans = answer_frames(run, queries.frames, rule)
    n = len(queries.frames)
    d2 = ans.answer_sq
    hit = ans.answering_source() == queries.truth
    frame_index = np.zeros(n, dtype=np.int64)
    for r in team:
        sel = np.flatnonzero(queries.robot == r)
        frame_index[sel] = np.arange(len(sel)) * stride
    areas = []
    for area in queries.areas:
        sel = queries.area == area
        members = np.flatnonzero(sel)
        order = members[np.argsort(d2[members], kind="stable")]
        areas.append(_summary(area, sel, ans, hit, d2, int(order[(len(order) - 1) // 2]), queries.dim))
    total = _summary("all", np.ones(n, dtype=bool), ans, hit, d2, -1, queries.dim)
    recorded = run.result.get("dataset")
    training = isinstance(recorded, dict) and recorded.get("manifest_sha256") == ds.identity
    dead = tuple((r.name, r.died_round) for r in run.dead)
    return DatasetAnswer(queries, ans, frame_index, tuple(areas), total, training, dead)


# ------------------------------------------------------------------ pictures

_PANEL_W, _PANEL_H = 1.9, 2.05   # inches per panel (an 80x60 frame shown at 2x at 100 dpi)
_DPI = 100


def _percent(provenance: dict, top: int = 2) -> str:
    items = sorted(provenance.items(), key=lambda kv: -kv[1])[:top]
    return ", ".join(f"{s} {100 * w:.0f}%" for s, w in items if w >= 0.005)


def _panel(fig, rect, vector, title: str, colour=None, bold: bool = False) -> None:
    """A picture (a frame, or a node as one) titled; ``vector`` None: an empty panel (a
    node of a feature whose training frames are not at hand)."""
    ax = fig.add_axes(rect)
    if vector is None:
        ax.text(0.5, 0.5, "(no picture: a feature\nvector, its dataset\nis not at hand)", ha="center", va="center",
                fontsize=6, transform=ax.transAxes)
    else:
        ax.imshow(np.clip(np.asarray(vector, dtype=np.float32).reshape(FRAME_SHAPE), 0.0, 1.0), cmap="gray",
                  vmin=0.0, vmax=1.0, interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_edgecolor(colour or (0.3, 0.3, 0.3))
        spine.set_linewidth(4.0 if colour is not None else 1.0)
    ax.set_title(title, fontsize=7, fontweight="bold" if bold else "normal", pad=3)


def _figure(cols: int, rows: int, header: str):
    """A figure of rows x cols panels under a header (wrapped to the figure's width);
    returns it and ``rect(row, col)``, the axes rectangle of a panel."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width = cols * _PANEL_W
    lines = [w for line in header.splitlines() for w in textwrap.wrap(line, max(20, int(width * 15)))]
    head = 0.15 + 0.14 * len(lines)
    height = rows * _PANEL_H + head
    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    fig.text(0.01, 1.0 - 0.08 / height, "\n".join(lines), fontsize=8, va="top", ha="left", linespacing=1.25)

    def rect(row: int, col: int) -> tuple:
        w, h = 0.84 * _PANEL_W, 0.62 * _PANEL_H  # a 4:3 frame with room for a 3-line title
        left = (col * _PANEL_W + 0.08 * _PANEL_W) / width
        bottom = ((rows - 1 - row) * _PANEL_H + 0.06 * _PANEL_H) / height
        return (left, bottom, w / width, h / height)

    return fig, rect


def _colours(sources) -> dict:
    from memory.figures import source_color_map  # matplotlib's colours: the picture path only

    return source_color_map(list(sources))


def write_image_picture(path, run: RunMemories, answer: ImageAnswer) -> Path:
    """The query frame beside each living robot's best node, each titled with the robot,
    its node, the distance and the node's provenance; the frame of a node in the colour
    of its dominant source (as the memory graphs), the team's answer in bold."""
    colours = _colours(run.config.sources)
    image = answer.image
    fig, rect = _figure(1 + len(answer.robots), 1,
                        f"run {run.path}\nquery {image.path}: the team's answer ({answer.rule}) is "
                        f"{answer.best.robot} node {answer.node}"
                        + ("" if answer.familiar is None else "" if answer.familiar
                           else ": UNFAMILIAR (beyond its threshold: not seen)"))
    _panel(fig, rect(0, 0), to_float(image.frame),
           f"query {image.kind} {image.size[0]}x{image.size[1]}\nas the robots see it:\n80x60 grey")
    living = {robot.name: robot for robot in run.team.living}
    for j, r in enumerate(answer.robots):
        label = f"{r.robot}{' (blind)' if r.area is None else ''}{'  ANSWER' if j == answer.answer else ''}"
        _panel(fig, rect(0, 1 + j), run.node_image(living[r.robot], r.node),
               f"{label}\nnode {r.node}, RMS {r.rms:.4f}\n{_percent(r.provenance)}",
               colour=colours.get(r.dominant), bold=j == answer.answer)
    return write_figure(path, fig, dpi=_DPI)


def write_dataset_picture(path, run: RunMemories, answer: DatasetAnswer) -> Path:
    """One column per area: its query of median distance (top) above the node that
    answers it (the team's answer, below), titled with the frame, the answering robot and
    node, the distance and the node's provenance."""
    colours = _colours(run.config.sources)
    q, ans = answer.queries, answer.answers
    fig, rect = _figure(len(answer.areas), 2,
                        f"run {run.path}\nqueries {q.dataset.path} (one frame in {q.stride} of each robot): per area, "
                        f"the query of median distance (top) and the node that answers it (below)")
    for col, summary in enumerate(answer.areas):
        k = summary.sample
        j = int(ans.answer[k])
        robot = run.team.living[j]
        node = int(ans.answer_node[k])
        prov = {s: float(w) for s, w in zip(robot.sources, robot.memory.provenance_[node])}
        d2 = float(ans.answer_sq[k])
        recognised = "recognised" if ans.answer_source[k] == q.truth[k] else "not recognised"
        _panel(fig, rect(0, col), to_float(q.images[k]),
               f"{summary.area}: robot{q.robot[k]} frame {answer.frame_index[k]}\n"
               f"{summary.recognised}/{summary.queries} of the area's\nqueries recognised")
        _panel(fig, rect(1, col), run.node_image(robot, node),
               f"{robot.name} node {node}, RMS {float(rms(d2, q.dim)):.4f}\n{_percent(prov)}\n{recognised}",
               colour=colours.get(str(ans.answer_source[k])))
    return write_figure(path, fig, dpi=_DPI)


__all__ = ["AnswerError", "AreaSummary", "DatasetAnswer", "ImageAnswer", "QueryImage", "RobotAnswer",
           "RunMemories", "answer_dataset", "answer_frames", "answer_image", "load_run", "open_query_dataset",
           "read_image", "rms",
           "write_dataset_picture", "write_image_picture"]
