"""What every task tells the rest of boidlab about itself: a :class:`TaskSpec`.

The command line (``boidlab train``, ``eval``, ``view``, ``config``), the sweeps, the
viewer and the Python API (:func:`boidlab.make`) read a task only through its spec, in
the registry :data:`boidlab.tasks.registry.TASKS`; a new experiment is its task module
(a config, a :class:`~boidlab.sim.episode.TaskBase` and a spec) and one line there.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from boidlab.core.config import require_choice
from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.io.weights import WeightsFile
from boidlab.policies import LinearQPolicy, Policy, RandomPolicy
from boidlab.sim.episode import Episode, Setup
from boidlab.sim.loop import run_episode
from boidlab.sim.seeding import Purpose, Streams, episode_streams

Options = Mapping[str, Any]
"""A run's choices beyond its configuration (the flock's size, the maze, ...), by name."""

Progress = Callable[[int, float], None]


@dataclass(frozen=True)
class Option:
    """A choice of a run beyond its configuration: the flock's size, the maze's name.

    ``default``: its value in an evaluation (and a sweep trial); ``train_default``: in
    training, or None where training does not take it (``train_help``: what it means
    there, if not ``help``). ``check(value)`` raises a
    :class:`ConfigError` naming what is wrong. ``flag``: its command-line form.
    """

    name: str
    kind: type
    help: str
    default: Any
    train_default: Any = None
    check: Callable[[Any], Any] | None = None
    sweep: bool = True
    train_help: str = ""

    @property
    def flag(self) -> str:
        """``--name`` on the command line."""
        return "--" + self.name.replace("_", "-")


def _same_config(config: Any, weights: WeightsFile, overrides: list[str]) -> Any:
    return config


def _weights_of(result: Any, config: Any, seed: int, options: Options) -> WeightsFile:
    return result.weights_file(config, seed)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class TaskSpec:
    """One experiment as the rest of boidlab sees it.

    - ``config``: its configuration class (every field has a default and help text);
      ``recipes``: feature set name -> the configuration its learner trains with, where
      that is not the defaults (:meth:`base_config`);
      ``section``: the field of it that holds the learner, its world and leader (empty:
      the whole configuration).
    - ``rules``: its policies besides ``q`` (learned, from weights) and ``random``:
      name -> ``make(config)``.
    - ``setup(config, policy, streams, options)``: the start of a run; ``options``: its
      run choices (:class:`Option`).
    - ``train(config, seed, options, progress, learner)``: Q-learn a policy
      (``learner``: a fresh DQN to train instead, where ``deep``), or None for a task
      that trains nothing of its own; ``weights(result, config, seed, options)``: a
      trained result as a weights file, written for ``weights_task`` (its own name
      unless given); ``adapt(config, weights, overrides)``: the configuration a loaded
      policy needs (what it was trained with); ``train_unit``: what an episode is called.
    - ``summarize(config, episode, options)``: a run's metrics (``metrics``: name ->
      description, ``formats``: name -> format); ``records``: they need the run's track;
      ``track(config, options)``: extra arrays a saved trajectory carries;
      ``title(options)``: a run's name in a table's header.
    - ``eval_steps`` and ``sweep_steps``: the default length of an evaluation and of a
      sweep trial; ``default_metric``: what a sweep plots by default.
    - ``sensing(policy, seed, options)``: the policy as it senses the world in a run of
      ``seed`` (behind a noise model its options name), or None where a task's birds
      always sense exactly (:meth:`sensed`).
    """

    name: str
    summary: str
    config: type
    rules: Mapping[str, Callable[[Any], Policy]]
    setup: Callable[[Any, Policy, Streams, Options], Setup]
    train: Callable[[Any, int, Options, Progress | None, Any], Any] | None
    summarize: Callable[[Any, Episode, Options], dict[str, float]]
    metrics: Mapping[str, str]
    formats: Mapping[str, str]
    default_metric: str
    eval_steps: int
    title: Callable[[Options], str]
    sweep_steps: int = 1000
    options: tuple[Option, ...] = ()
    train_unit: str = "episode"
    deep: bool = True
    records: bool = False
    adapt: Callable[[Any, WeightsFile, list[str]], Any] = _same_config
    weights: Callable[[Any, Any, int, Options], WeightsFile] = _weights_of
    weights_task: str | None = None
    section: str = ""
    track: Callable[[Any, Options], dict[str, Any]] | None = None
    recipes: Mapping[str, Callable[[], Any]] = field(default_factory=dict)
    sensing: Callable[[Policy, int, Options], Policy] | None = None

    def base_config(self, features: object = None) -> Any:
        """The configuration a run starts from: the defaults, or where the learner of
        ``features`` is more than its feature set (its reward, its curriculum) the
        configuration it trains with (``recipes``). Anything but a recipe's name (None,
        another feature set, a value of the wrong type that the configuration will
        refuse) starts from the defaults."""
        recipe = self.recipes.get(features) if isinstance(features, str) else None
        return recipe() if recipe is not None else self.config()

    @property
    def weights_kind(self) -> str:
        """The task named in its weights files."""
        return self.weights_task or self.name

    @property
    def policies(self) -> tuple[str, ...]:
        """The policy names a run of this task takes."""
        return ("q", *self.rules, "random")

    @property
    def trains(self) -> bool:
        """Whether the task trains a policy of its own (``boidlab train TASK``)."""
        return self.train is not None

    def trained(self, config: Any, seed: int, options: Options | None = None) -> Any:
        """:attr:`train` with no progress and the linear learner; a task that trains
        nothing is a ConfigError that says whose weights its q flies."""
        if self.train is None:
            raise ConfigError(
                f"{self.name} trains no policy of its own; its q flies {self.weights_kind} "
                f"weights (boidlab train {self.weights_kind})"
            )
        return self.train(config, seed, self.options_for(options, train=True), None, None)

    def make_policy(
        self,
        name: str,
        config: Any,
        *,
        weights: WeightsFile | None = None,
        epsilon: float = 0.0,
    ) -> Policy:
        """The policy called ``name`` for ``config``: ``q`` from ``weights`` (exploring
        with ``epsilon``), one of the task's rule-based ones, or ``random``."""
        require_choice(self.name, "policy", name, self.policies)
        if name == "random":
            return RandomPolicy()
        if name != "q":
            return self.rules[name](config)
        if weights is None:
            raise BoidlabError("the q policy needs a weights file (--weights FILE)")
        return LinearQPolicy(
            weights.feature_set, weights.weights, epsilon=epsilon, n_updates=weights.n_updates
        )

    def options_for(self, given: Options | None = None, *, train: bool = False) -> dict[str, Any]:
        """The run's options: each one ``given`` or its default (training's, with
        ``train``), checked; an unknown name is a ConfigError naming the valid ones."""
        given = dict(given or {})
        known = {o.name: o for o in self.options if not train or o.train_default is not None}
        extra = {"weights", "follower"}  # objects a run may be handed, not choices
        for name in given:
            if name not in known and name not in extra:
                valid = ", ".join(known) or "none"
                raise ConfigError(f"{self.name} has no option {name!r} (its options: {valid})")
        out: dict[str, Any] = {}
        for option in known.values():
            value = given.get(option.name, option.train_default if train else option.default)
            if option.check is not None:
                option.check(value)
            out[option.name] = value
        out.update({k: v for k, v in given.items() if k in extra})
        return out

    def sensed(self, policy: Policy, seed: int, options: Options) -> Policy:
        """``policy`` as it senses the world in a run of ``seed`` with these (checked)
        ``options``: behind the noise model they name, where the task has ``sensing``."""
        return policy if self.sensing is None else self.sensing(policy, seed, options)

    def run(
        self,
        config: Any,
        policy: Policy,
        seed: int,
        steps: int | None = None,
        options: Options | None = None,
        *,
        record: bool = False,
    ) -> Episode:
        """One evaluation run of ``policy``: the seed fixes its start and leader."""
        (streams,) = episode_streams(seed, Purpose.EVAL, 1)
        chosen = self.options_for(options)
        setup = self.setup(config, self.sensed(policy, seed, chosen), streams, chosen)
        return run_episode(
            setup, steps or self.eval_steps, record=record or self.records, metrics=True
        )
