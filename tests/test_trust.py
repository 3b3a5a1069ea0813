"""Nothing silently wrong: every override reaches its set-ups, absurd input is refused in one line before
anything runs, nothing non-finite is stored, and the store never moves what it did not write."""

import json
import math

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from ctrl_exp import identity, store
from ctrl_exp.config import CONF_DIR, build_setup, setup_configs
from ctrl_exp.preflight import preflight

from .helpers import TINY


def _configs(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
        return setup_configs(cfg, overrides)


def test_overrides_reach_every_cell_of_a_preset():
    overrides = ["experiment=smoke", "agent.eps_rl=0.1", "reward.velocity_weight=0.5", "reward.prize=3",
                 "learning.gamma=0.9", "tutor.eps_c=0.05", "env.m=1.1", "sessions=2"]
    configs = _configs(overrides)
    assert len(configs) == 5
    setups = [build_setup(c) for c in configs]
    assert all(s.eps_rl == 0.1 and s.reward.velocity_weight == 0.5 and s.gamma == 0.9 for s in setups)
    assert all(s.plant.m == 1.1 for s in setups)
    assert all(s.eps_c == 0.05 for s in setups if s.agent != "ql")  # QL reads no tutor: its cells leave it out
    assert all(c["sessions"] == 2 for c in configs)
    # the prize exists only in the distance reward: it reaches those cells, and only those
    assert [s.reward.prize for s in setups if s.reward.name == "distance"] == [3, 3, 3]
    assert {s.agent for s in setups} == {"ql", "ctql", "pctql"}


def test_preset_cells_equal_the_single_set_up_commands():
    """A grid cell is exactly what the same set-up gives on its own command line."""
    grid = _configs(["experiment=smoke", "agent.eps_rl=0.2"])
    alone = _configs(["agent=ql", "reward=gym", "agent.eps_rl=0.2", "sessions=3", "episodes=1500",
                      "robustness.setups=100"])[0]
    cell = next(c for c in grid if c["agent"]["name"] == "ql" and c["reward"]["name"] == "gym")
    assert identity.of(build_setup(cell), 0, cell["robustness"]) == \
        identity.of(build_setup(alone), 0, alone["robustness"])


def _refused(args, capsys, config="config"):
    with pytest.raises(SystemExit) as exc:
        preflight(args, config)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("args,needle", [
    (["experiment=smoke", "omega=0.5"], "omega="),
    (["-m", "experiment=smoke", "agent=ctql"], "agent="),
    (["-m", "experiment=smoke", "reward.prise=3"], "reward.prise"),
    (["env.l=1e-200"], "env.l=1e-200"),
    (["env.m=1e-310"], "env.m="),
    (["-m", "omega=0.5,0.99", "hydra.launcher.n_jobs=1"], "omega=0.99"),
    (["-cd", str(CONF_DIR), "-m", "omega=0.5,0.6,0.99"], "omega=0.99"),
    (["-m", "experiment=smoke", "hydra.sweeper.params.cell=range(0,7)"], "cell=5"),
    (["-m", "hydra.sweeper.params.omega=0.5,0.99"], "hydra.sweeper.params.omega"),
    (["-m", "omega=0.1,0.2,0.99", "seed=range(0,1000)"], "omega=0.99"),
    (["-m", "omega=0.1", "seed=range(-1,1000)"], "seed=-1"),
    (["results_dir="], "results_dir="),
    (["results_dir=null"], "results_dir="),
    (["force=no"], "force="),
    (["progress=maybe"], "progress="),
    (["+learning.gama=0.5"], "learning.gama"),
    (["+agent.foo=1"], "agent.foo"),
    (["+bogus=1"], "bogus"),
    (["discretization.velocities=[-8,0,1e-9,8]"], "discretization.velocities"),
    (["discretization.velocities=[-8,0,0.00001,8]"], "discretization.velocities"),
    (["discretization.actions=[-1e308,1e308]"], "discretization.actions"),
    (["discretization=5"], "discretization="),
    (["learning=5"], "learning="),
    (["robustness=null"], "robustness="),
    (["~metrics"], "metrics="),
    (["tutor=lqr", "tutor.r=inf"], "tutor.r="),
    (["tutor.k=[a,b]"], "tutor.k="),
    (["episodes=2000000000"], "episodes=2000000000"),
    (["agent=ql", "agent=ctql"], "agent is given twice"),
    (["env.m=0"], "env.m=0 is not allowed: expected a number in [0.001, 1000]"),  # as for env.m=0.0001
    (["env=cartpole", "env.masscart=0"], "env.masscart=0 is not allowed: expected a number in [0.001, 1000]"),
    (["tutor=lqr", "tutor.r=-1"], "tutor.r=-1 is not allowed: expected a finite number > 0"),  # as written
    # a deleted setting would be read as its option's default (learner.tau) or refused as missing (omega): one rule
    (["agent=pctql", "~omega"], "~omega is not allowed: expected omega=<value> (every setting has a value"),
    (["learner=dqn", "~learner.tau"], "~learner.tau is not allowed: expected learner.tau=<value>"),
    (["~env.m"], "~env.m is not allowed: expected env.m=<value>"),
    (["env=cartpole", "~env.name"], "~env.name is not allowed: expected env.name=<value>"),  # not 'pendulum'
    # a key no option of the section has: the section's settings, not Hydra's "Could not delete from config"
    (["~learning.nope"], "~learning.nope is not allowed: expected a setting of learning (alpha_scale, gamma, q_init) "
                         "as learning.<key>=<value>: learning.nope is none of them\n"),
    # the keys of the option a grid cell chooses, not only the base config's (learner=q: ['name'])
    (["-m", "grid=[{agent: ql, learner: dqn}]", "learner.tau=0.5"], "expected a key of learner: ['batch', 'buffer', "),
    (["-m", "grid=[{agent: ql, learner: dqn}]", "learner.tau=0.5"], "(another option of the grid's cells has it: "
                                                                  "++learner.tau=0.5 sets it there"),
    # the value as typed, not as parsed (2.0, 'maybe'), also with ++ and for a sweep's own value
    (["learner=dqn", "++learner.tau=2"], "error: ++learner.tau=2 is not allowed: expected a number in (0, 1]\n"),
    (["-m", "learner=dqn", "learner.tau=0.5,2"], "error: learner.tau=2 is not allowed: expected a number in (0, 1]\n"),
    (["learner=dqn", "++learner.double=maybe"], "error: ++learner.double=maybe is not allowed: expected true or "
                                                "false\n"),
    (["agent=ql", "~tutor.action"], "~tutor.action is not allowed: expected tutor.action=<value>"),
    (["-m", "agent=ql,ctql", "~learner"], "~learner is not allowed: expected learner=<option> (a config group "
                                          "takes exactly one option)"),
    # Hydra's delete-if-equal form reaches a grid cell's own set too (a plain ~key there is no key=value)
    (["-m", 'grid=[{agent: ql, set: ["~learning.q_init=0.0"]}]'], "~learning.q_init=0.0 in grid[0].set is not "
                                                                   "allowed: expected learning.q_init=<value>"),
    (["tutor=energy", "tutor.inner=lqr"], "tutor.q=None is not allowed: expected numbers; a tutor without the key "
                                          "gets it with ++tutor.q=..."),
    (["steps=100"], "metrics.n_minus=300 is not allowed: expected an integer in [0, steps) = [0, 100) (the goal "
                    "test's window within an episode: with so few steps, set metrics.n_minus too)"),
])
def test_refused_before_anything_runs(args, needle, capsys, tmp_path):
    results = tmp_path / "never"
    err = _refused([*args, f"results_dir={results}"] if not any(a.startswith("results_dir") for a in args)
                   else args, capsys)
    assert needle in err
    assert not results.exists()  # a refused command creates no results folder


@pytest.mark.parametrize("args,needle", [
    (["agent=ql", "tutor=lqr"], "tutor=lqr is not allowed: it reaches no set-up of this command; expected a scheme "
                                "with a tutor (agent=ctql or agent=pctql): QL never asks the tutor"),
    (["agent=ql", "tutor.eps_c=0.5"], "tutor.eps_c=0.5 is not allowed: it reaches no set-up"),
    (["agent=ctql", "omega=0.5"], "omega=0.5 is not allowed: it reaches no set-up of this command; expected "
                                  "agent=pctql"),
    (["-m", "agent=ql,ctql", "omega=0.5"], "omega=0.5 is not allowed: it reaches no set-up"),
    (["+agent.state_threshold=0.1"], "+agent.state_threshold=0.1 is not allowed: it reaches no set-up of this "
                                     "command; expected agent=ctql"),
    (["+tutor.switch_angle=1"], "+tutor.switch_angle=1 is not allowed: it reaches no set-up of this command; "
                                "expected a key the gain tutor reads: ['action', 'eps_c', 'k', 'method']"),
    (["tutor=poles", "+tutor.k=[1,2]"], "a key the poles tutor reads: ['action', 'eps_c', 'method', 'poles']"),
    (["tutor=energy", "+tutor.q=[[1,0],[0,1]]"], "a key the energy tutor with inner=gain reads"),
    (["tutor=near_top", "+tutor.pump_gain=1"], "+tutor.pump_gain=1 is not allowed"),
    (["+tutor.model.m=2"], "+tutor.model.m=2 is not allowed"),
    (["-m", "experiment=smoke", "+tutor.switch_angle=1"], "+tutor.switch_angle=1 is not allowed"),
    (["++reward.torque_weight=0.5"], "++reward.torque_weight=0.5 is not allowed: it reaches no set-up of this "
                                     "command; expected a key the distance reward reads here: ['name', 'prize', "),
    (["reward=gym", "++reward.prize=1"], "expected a key the gym reward reads here: ['name', 'torque_weight', "),
    (["-m", "agent=ql", "omega=0.02,0.05"], "omega=0.02,0.05 is not allowed: it reaches no set-up"),  # as written
    (["-m", "experiment=ctql_ablation", "omega=0.05"], "omega=0.05 is not allowed: it reaches no set-up of this "
                                                       "command (its grid sets each set-up's agent, reward and omega)"),
    (["learner=dqn", "learning.q_init=0.5"], "learning.q_init=0.5 is not allowed: it reaches no set-up of this "
                                             "command; expected a tabular learner (learner=q, sarsa or "
                                             "expected_sarsa): DQN has no table to start from"),
    (["learner=dqn", "learning.alpha_scale=10"], "expected a tabular learner (learner=q, sarsa or expected_sarsa): "
                                                 "DQN's step size is learner.learning_rate"),
    (["learner=dqn", "discretization.velocities=[-8,0,8]"], "expected a tabular learner: DQN sees the state "
                                                            "itself and reads only discretization.actions"),
    (["+learner.batch=32"], "+learner.batch=32 is not allowed: it reaches no set-up of this command; expected "
                            "learner=dqn: the Q-network's settings (the tabular learners have none)"),
])
def test_an_override_no_set_up_reads_is_refused(args, needle, capsys, tmp_path):
    """Before, each of these ran and gave the set-up without it, under the same identity as without it."""
    results = tmp_path / "never"
    err = _refused([*args, f"results_dir={results}"], capsys)
    assert err.startswith("error: ") and needle in err, err
    assert not results.exists()


@pytest.mark.parametrize("args", [
    ["-m", "agent=ql,pctql", "tutor=lqr"],  # the tutor reaches the pCTQL job: enough in a sweep
    ["-m", "agent=ql,ctql,pctql", "omega=0.1,0.2"],
    ["-m", "experiment=smoke", "tutor.eps_c=0.05"],  # and in a grid: it reaches every set-up it applies to
    ["-m", "experiment=smoke", "++agent.state_threshold=0.1"],  # the ctql cell has the key, the others do not
    ["agent=ctql", "agent.state_threshold=0.1"],
    ["tutor=energy", "tutor.inner=poles", "+tutor.poles=[0.9,0.8]"],
    ["agent=ql", "learner=sarsa", "agent.eps_rl=0.1"],
    # a preset's own sweep (tutor_study's omega and tutor) is not the user's: the QL and CTQL jobs do not need it
    ["-m", "experiment=tutor_study", "agent=ql,ctql", "tutor=paper", "env.integrator=euler"],
    ["-m", "experiment=cartpole", "reward.velocity_weight=0.2"],  # its distance cells read it, its gym ones do not
])
def test_an_override_some_set_up_reads_is_accepted(args, tmp_path):
    preflight([*args, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m"], "config")


def test_unused_keys_are_the_keys_the_store_identity_ignores():
    """config.unused_keys against the independent truth of what a set-up is: a changed value of a key changes the
    set-up's identity in the store exactly when the key is not unused, for every scheme and tutor."""
    import copy

    from ctrl_exp.config import unused_keys

    foreign = {"k": [4.0, 1.5], "poles": [0.9, 0.8], "q": [[2.0, 0.0], [0.0, 1.0]], "r": 2.0, "switch_angle": 0.3,
               "pump_gain": 0.5, "model": {"l": 1.3}, "inner": "poles", "action": "continuous", "eps_c": 0.05}
    checked = 0
    for agent in ("ql", "ctql", "pctql"):
        for tutor in ("paper", "poles", "lqr", "energy", "near_top"):
            base = _configs([f"agent={agent}", f"tutor={tutor}"])[0]

            def ident(c):
                return identity.of(build_setup(c), 0, c["robustness"])

            before = ident(base)
            changes = [(f"tutor.{k}", ("tutor", k, v)) for k, v in foreign.items()] + [
                ("omega", (None, "omega", 0.2)), ("agent.state_threshold", ("agent", "state_threshold", 0.1))]
            for key, (section, name, value) in changes:
                c = copy.deepcopy(base)
                (c[section] if section else c)[name] = value
                if name == "inner":  # pole placement near the top needs its poles
                    c["tutor"].setdefault("poles", foreign["poles"])
                used = not any(key == u or key.startswith(u + ".") for u in unused_keys(c))
                assert (ident(c) != before) == used, (agent, tutor, key, used)
                checked += 1
    assert checked == 3 * 5 * 12


@pytest.mark.parametrize("config,args,needle", [
    ("config", ["sesions=2"], "sesions=2 is not allowed: expected a key of the config: ['agent', 'baseline', "),
    ("config", ["sesions=2"], "(is it a typo of sessions?)"),
    ("config", ["-m", "sesions=1,2"], "sesions=1,2 is not allowed: expected a key of the config: "),
    ("config", ["learning.gama=0.9"], "learning.gama=0.9 is not allowed: expected a key of learning: "
                                      "['alpha_scale', 'gamma', 'q_init'] (is it a typo of learning.gamma?)"),
    ("config", ["lerning.gamma=0.9"], "(is it a typo of learning?)"),
    ("config", ["env.mass=2"], "env.mass=2 is not allowed: expected a key of env: ['dt', 'g', "),
    ("config", ["env.mass=2"], "'theta_dot0'] (is it a typo?)"),  # no key near it, none to add: no plus offered
    # a key ctrl-exp knows: ++ where it would reach a set-up, else at once what ++ would get
    ("config", ["-m", "experiment=smoke", "agent.state_threshold=0.1"], "agent.state_threshold=0.1 is not allowed: "
     "expected a key of agent: ['eps_rl', 'name', 'state_threshold'] (another option of the grid's cells has it: "
     "++agent.state_threshold=0.1 sets it there and adds it to the others)"),  # the smoke grid's CTQL cell has it
    ("config", ["agent.state_threshold=0.1"], "agent.state_threshold=0.1 is not allowed: it reaches no set-up of "
                                              "this command; expected agent=ctql"),
    ("config", ["tutor=paper", "tutor.inner=lqr"], "tutor.inner=lqr is not allowed: it reaches no set-up of this "
                                                   "command; expected a key the gain tutor reads"),
    ("config", ["env=cartpole", "env.m=1"], "env.m=1 is not allowed: expected a key of the cartpole: ['force_mag', "),
    ("config", ["tutor=energy", "tutor.switch_angl=0.3"], "(is it a typo of tutor.switch_angle?)"),
    ("config", ["-m", "tutor=paper,energy", "tutor.swich_angle=0.3"], "(is it a typo of tutor.switch_angle?)"),
    ("config", ["hydra.job.chdr=true"], "hydra.job.chdr=true is not allowed: expected a key of hydra.job: "),
    ("config", ["hydra.job.chdr=true"], "(is it a typo of hydra.job.chdir?)"),
    ("config", ["hydra.job.foo=1"], "(is it a typo?)"),  # Hydra's structured node takes no new key
    # a key that goes on into a list by a name or past its end, or into a single value (Hydra: "Error merging
    # override", int()'s "invalid literal", or its +key hint)
    ("config", ["tutor.k.foo=1"], "tutor.k.foo=1 is not allowed: tutor.k is a list of 2 item(s): set one of them as "
                                  "tutor.k.0 to tutor.k.1, or the whole list as tutor.k=[5.83, 1.83]"),
    ("config", ["agent=ctql", "tutor.k.2=1"], "tutor.k.2=1 is not allowed: tutor.k is a list of 2 item(s)"),
    ("config", ["agent=ctql", "tutor.k.0.x=1"], "tutor.k.0.x=1 is not allowed: tutor.k.0 is a single value (5.83), "
                                                "not a section: set it as tutor.k.0=1"),
    ("config", ["learning.gamma.x=1"], "learning.gamma.x=1 is not allowed: learning.gamma is a single value (0.97), "
                                       "not a section: set it as learning.gamma=1"),
    ("config", ["hydra.job.name.x=1"], "hydra.job.name.x=1 is not allowed: hydra.job.name is a single value, not a "
                                       "section: set it as hydra.job.name=1"),
    ("report", ["figures.x=1"], "figures.x=1 is not allowed: figures is a single value (null), not a section"),
    ("report", ["nme=x"], "nme=x is not allowed: expected a key of the config: ['curves', 'figures', 'name', "
                          "'report_dir', 'results_dir', 'select', 'sessions', 'title'] (is it a typo of name?)"),
])
def test_a_key_the_config_lacks_names_the_keys_there_are(config, args, needle, capsys, tmp_path):
    """Hydra's "Could not override 'x'. To append to your config use +x=..." offered a plus that the checks then
    refused: the line names the keys there are, the nearest one, or how to add a key ctrl-exp knows."""
    err = _refused([*args, f"results_dir={tmp_path}/never"], capsys, config=config)
    assert err.startswith("error: ") and needle in err, err
    assert "Could not override" not in err and "Error merging" not in err and "invalid literal" not in err


@pytest.mark.parametrize("config,args,needle", [
    # lines Hydra's grammar cannot read: its message and a link, never the traceback of an explanation that parses
    # the other overrides again (a dotted key beside them)
    ("config", ["seed=${", "metrics.n_minus=5"], "error: seed=${ is not allowed: expected key=value in Hydra's "
                                                 "override grammar (extraneous input '{' expecting <EOF>; https://"),
    ("config", ["seed=\u00fc", "metrics.n_minus=5"], "(it does not read '\u00fc' at position 6; "),
    ("config", ["omega", "tutor.eps_c=0.1"], "error: omega is not allowed: expected key=value in Hydra's override "
                                             "grammar (missing EQUAL at '<EOF>'"),
    ("config", ["tutor.k=[1,2", "metrics.n_minus=5"], "error: tutor.k=[1,2 is not allowed: expected key=value"),
    ("report", ["name=${", "figures=[curves]"], "error: name=${ is not allowed: expected key=value"),
    # sweeps that list nothing, or that the basic sweeper does not list
    ("config", ["-m", "seed=range(3,0)", "metrics.n_minus=5"], "error: seed=range(3,0) is not allowed: expected a "
                                                               "sweep of at least one value"),
    ("config", ["-m", "agent=glob(zz*)"], "error: agent=glob(zz*) is not allowed: expected a sweep of at least one"),
    ("config", ["-m", "seed=range(0,3,0)"], "error: seed=range(0,3,0) is not allowed: expected a sweep Hydra can "
                                            "list (range() arg 3 must not be zero)"),
    ("config", ["-m", "omega=interval(0,0.5)"], "error: omega=interval(0,0.5) is not allowed: expected choice(...), "
                                                "range(...), glob(...) or a,b,c"),
    ("config", ["-m", "omega=choice()"], "empty choice is not legal"),
])
def test_an_unreadable_line_or_an_empty_sweep_is_one_line(config, args, needle, capsys, tmp_path):
    err = _refused([*args, f"results_dir={tmp_path}/never"], capsys, config=config)
    assert needle in err, err
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("config,args,needle", [
    # tutor.inner named, not tutor.method
    ("config", ["tutor=energy", "tutor.inner=foo"], "error: tutor.inner=foo is not allowed: expected one of "
                                                    "['gain', 'poles', 'lqr'] (how the energy tutor's -K x"),
    ("config", ["env=cartpole", "tutor=energy"],
     "error: tutor.method=energy is not allowed: the energy tutor is the pendulum's; expected a linear tutor -K x "
     "for the cartpole (tutor.method gain, poles or lqr: tutor=cartpole_lqr or cartpole_pole_only)"),
    ("config", ["env.name=cartpole"], "error: env.name=cartpole is not allowed: expected pendulum, the plant whose "
                                      "keys env has: a plant is chosen with env=cartpole"),  # not env.dt
    ("config", ["env.name=[cartpole]"], "error: env.name=[cartpole] is not allowed: expected one of ['pendulum', "
                                        "'cartpole'] (a plant is chosen with env=<plant>)"),  # not unhashable
    ("config", ["env.name=foo"], "error: env.name=foo is not allowed: expected one of ['pendulum', 'cartpole']"),
    ("config", ["seed=${nope}"], "error: seed=${nope} is not allowed: expected an interpolation that resolves "
                                 "(Interpolation key 'nope' not found)"),
    ("config", ["+tutor=energy"], "error: +tutor=energy is not allowed: tutor has an option already; expected another "
                                  "option with tutor=energy"),
    ("config", ["=5"], "error: =5 is not allowed: expected key=value (the key is missing)"),
    ("config", ["--bogus-flag"], "error: --bogus-flag is not allowed: expected one of Hydra's flags ['--cfg', "),
    ("report", ["--bogus"], "error: --bogus is not allowed: expected one of Hydra's flags"),
    ("config", ["--info", "sessions=1"], "error: --info sessions=1 is not allowed: expected --info followed by one of "
                                         "['all', 'config', 'defaults', 'defaults-tree', 'plugins', 'searchpath']"),
    ("config", ["--cfg", "bogus"], "error: --cfg bogus is not allowed: expected --cfg followed by one of ['job', "),
    ("config", ["--info", "-m"], "error: --info -m is not allowed: expected one of --run, --multirun (-m), --cfg, "
                                 "--info and --shell-completion at a time"),  # Hydra: a ValueError traceback
    ("config", ["-cn", "nope"], "error: --config-name=nope is not allowed: expected one of ['config', 'report']"),
    ("config", ["-cp", "/nonexistent"], "error: --config-path='/nonexistent' is not allowed: expected an existing"),
    ("config", ["-m", "agent=ql,ctql", "agent.state_threshold=0.1,0.2"], "(another option of the sweep has it: "
                                                                         "++agent.state_threshold=0.1,0.2 sets it"),
    # a single run has no launcher: these did nothing
    ("config", ["hydra.launcher.n_jobs=2"], "error: hydra.launcher.n_jobs=2 is not allowed without -m: a single run "
                                            "has no launcher or sweeper (its sessions' workers are set with jobs=N)"),
    ("config", ["hydra/launcher=slurm"], "error: hydra/launcher=slurm is not allowed without -m"),
    ("config", ["hydra.run.dir="], "error: hydra.run.dir= is not allowed: expected a folder"),
])
def test_what_the_hostile_pass_found_is_one_line_naming_what_was_written(config, args, needle, capsys, tmp_path):
    err = _refused([*args, f"results_dir={tmp_path}/never"], capsys, config=config)
    assert needle in err, err
    assert not (tmp_path / "never").exists()


def test_hydras_run_flag_is_a_flag_of_hydras(tmp_path):
    """--run (-r) is Hydra's: a single run, checked like one without it."""
    from ctrl_exp.preflight import Args, preflight

    assert Args(["-r", "seed=1"]).overrides == ["seed=1"] and Args(["--run"]).unknown is None
    preflight(["--run", "sessions=1", f"results_dir={tmp_path}/s"], "config")  # no SystemExit


def test_a_zeros_sign_makes_no_set_up_of_its_own():
    """omega=-0.0 was a set-up beside omega=0 (another store key, the same numbers); q_init=-0.0 the same key as
    q_init=0 with Q-tables of other bytes."""
    keys = set()
    for extra in (["omega=0"], ["omega=-0.0"], ["omega=0.0", "learning.q_init=-0.0"],
                  ["omega=-0.0", "tutor.k=[5.83,1.83]"]):
        (c,) = _configs(extra)
        setup = build_setup(c)
        assert math.copysign(1, setup.omega) == 1 and math.copysign(1, setup.q_init) == 1
        keys.add(identity.key(setup, identity.of(setup, 0, c["robustness"])))
    assert len(keys) == 1, keys


def test_a_glob_sweep_of_a_config_group_lists_its_options():
    """glob() of a config group is Hydra's (its parser needs the config loader): the preflight lists the same
    jobs as the basic sweeper would, instead of refusing it with "ConfigLoader is not set"."""
    from hydra import initialize_config_dir

    from ctrl_exp import CONF_DIR
    from ctrl_exp.preflight import job_overrides

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        jobs = job_overrides(["-m", "agent=glob(*ctql)", "seed=1"])
    assert sorted(j[0] for j in jobs) == ["agent=ctql", "agent=pctql"]


def test_unread_reward_weights_are_the_keys_the_store_identity_ignores():
    """The rewards' part of config.unused_keys against the store identity: a changed weight the reward reads
    changes the set-up's identity; one it does not read leaves it or is refused (the cart-pole's gym reward)."""
    import copy

    from ctrl_exp.config import ConfigError, unused_keys

    checked = 0
    for env in ("pendulum", "cartpole"):
        for reward in ("distance", "gym"):
            extra = ["tutor=cartpole_lqr", "metrics=cartpole"] if env == "cartpole" else []
            base = _configs([f"env={env}", f"reward={reward}", *extra])[0]
            before = identity.of(build_setup(base), 0, base["robustness"])
            for name in ("velocity_weight", "torque_weight", "prize", "prize_radius"):
                c = copy.deepcopy(base)
                c["reward"][name] = 0.5
                used = f"reward.{name}" not in unused_keys(c)
                try:
                    changed = identity.of(build_setup(c), 0, c["robustness"]) != before
                except ConfigError:
                    assert not used, (env, reward, name)  # refused where it is not read: never silent
                    checked += 1
                    continue
                assert changed == used, (env, reward, name, used)
                checked += 1
    assert checked == 16


def test_a_grid_cell_leaves_out_what_its_set_up_does_not_read():
    configs = _configs(["experiment=cartpole", "reward.velocity_weight=0.2"])
    weights = {(c["agent"]["name"], c["reward"]["name"]): c["reward"].get("velocity_weight") for c in configs}
    assert {w for (_, r), w in weights.items() if r == "distance"} == {0.2}
    assert {w for (_, r), w in weights.items() if r == "gym"} <= {None, 0.1}  # the preset's: the gym reward's default


def test_long_seed_sweep_is_checked_fast(capsys, tmp_path):
    import time
    start = time.perf_counter()
    preflight(["-m", "omega=0.1,0.2", "seed=range(0,3000)", f"results_dir={tmp_path}/s"], "config")
    assert time.perf_counter() - start < 30  # was > 150 s for 2000 of 3000 jobs, the rest unchecked


def test_huge_gain_maps_to_the_largest_torque():
    """The nearest-value search is right for every finite value (it wrapped to index 0 above ~1e17)."""
    from ctrl_exp import kernel
    from ctrl_exp.grid import Grid, nearest_index
    g = Grid.paper()
    scale = kernel.bucket_scale(g.actions, g.actions_lut)
    for x in (1e18, -1e18, 1e300, -1e300, np.inf, -np.inf, 2.0000001, -2.0000001, 1e17, 0.0):
        assert kernel.nearest(g.actions, g.actions_lut, scale, x) == nearest_index(g.actions, x)
    assert kernel.nearest(g.actions, g.actions_lut, scale, -1e18 * 3.14) == 0


def test_non_finite_session_is_never_stored():
    """Bypassing the plant's ranges on purpose: the session's NaN is caught before anything is written."""
    import dataclasses

    from ctrl_exp.agents import Setup
    from ctrl_exp.plants.pendulum import Pendulum
    from ctrl_exp.session import NonFiniteError, run_session
    plant = Pendulum()
    object.__setattr__(plant, "g", float("nan"))  # what no validated config can give
    setup = Setup(agent="ql", episodes=5, steps=20, n_minus=10)
    object.__setattr__(setup, "plant", plant)
    assert np.isnan(dataclasses.asdict(setup.plant)["g"])
    with pytest.raises(NonFiniteError, match=r"QL \(distance\), session 0: episode 1 has J = nan"):
        run_session(setup, 0, 0, np.empty((0, 4)))


def _run(overrides):
    """What the command line runs after its preflight, in this process (fast: the kernel is loaded once)."""
    from ctrl_exp.runner import run
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
        return run(cfg, overrides=overrides)


def test_a_users_file_is_never_moved(tmp_path):
    import shutil
    args = ["agent=ql", *TINY, f"results_dir={tmp_path}/s"]
    (d,) = _run(args)
    shutil.rmtree(d)
    d.write_text("my notes")  # a user's file with the set-up's name
    with pytest.raises(store.StoreError, match="move it away"):
        _run([*args, "force=true"])
    assert d.read_text() == "my notes" and not list((tmp_path / "s").glob(".old-*"))
    d.unlink()
    shutil.rmtree(tmp_path / "s" / ".locks")
    (tmp_path / "s" / ".locks").write_text("mine too")
    with pytest.raises(store.StoreError, match=r"\.locks"):
        _run(args)
    assert (tmp_path / "s" / ".locks").read_text() == "mine too"


def test_shared_set_up_config_is_the_same_whoever_computes_it(tmp_path):
    """QL ignores omega: the QL set-up computed by an omega=0.001 job and by an omega=0.01 job is one
    folder with the same config.yaml bytes."""
    outs = []
    for omega in ("0.001", "0.01"):
        (d,) = _run(["agent=ql", f"omega={omega}", *TINY, f"results_dir={tmp_path}/{omega}"])
        outs.append((d.name, (d / "config.yaml").read_bytes()))
    assert outs[0] == outs[1]
    meta = json.loads((tmp_path / "0.01" / outs[0][0] / "meta.json").read_text())
    assert meta["omega"] is None


def test_preset_override_reaches_the_store(tmp_path, capsys):
    overrides = ["experiment=smoke", "agent.eps_rl=0.1", "reward.velocity_weight=0.5", *TINY,
                 f"results_dir={tmp_path}/s"]
    for cell in range(5):  # as the multirun's jobs do
        _run([*overrides, f"cell={cell}"])
    metas = [json.loads((d / "meta.json").read_text()) for d in (tmp_path / "s").iterdir()
             if not d.name.startswith(".")]
    assert len(metas) == 5
    assert all(m["identity"]["eps_rl"] == 0.1 and m["identity"]["reward"]["velocity_weight"] == 0.5 for m in metas)
    assert "nan" not in capsys.readouterr().out  # a single value prints as such, never "± nan"


@pytest.mark.parametrize("delay", [0.1, 1.0])  # in the kernel's first call (seen to end as status -2), mid-session
def test_ctrl_c_is_one_line_and_leaves_nothing_half_written(tmp_path, delay):
    import signal
    import subprocess
    import sys
    import time
    results = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "ctrl_exp", "agent=ql", "sessions=2", "episodes=200000",
                             "steps=100", "metrics.n_minus=60", "robustness.setups=5", "progress=false", "jobs=1",
                             f"results_dir={results}", f"hydra.run.dir={tmp_path}/h"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # background jobs of a shell inherit SIGINT ignored: the default, as in a terminal
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 60
    while time.time() < deadline and not (results / ".locks").is_dir():  # computing has begun
        time.sleep(0.05)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("interrupted:")
    assert not [p for p in results.iterdir() if not p.name.startswith(".")]  # nothing visible, nothing partial


def test_no_writable_numba_cache_means_uncached_with_one_warning(monkeypatch, caplog):
    """Where no cache folder can be written (HOME unset, a read-only install), the kernel runs uncached
    instead of numba raising at import."""
    import tempfile

    from ctrl_exp import kernel

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.delenv("HOME", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)
    with caplog.at_level("WARNING", logger="ctrl_exp.kernel"):
        assert kernel._cache_usable() is False
    assert len(caplog.records) == 1 and "NUMBA_CACHE_DIR" in caplog.records[0].getMessage()
    monkeypatch.undo()
    assert kernel._cache_usable() is True


@pytest.mark.parametrize("run, key", [(["agent=ql"], "hydra.run.dir"), (["-m", "agent=ql,ctql"], "hydra.sweep.dir")])
def test_read_only_working_folder_is_one_line(tmp_path, run, key):
    """Hydra writes its output folder before the app runs: from a read-only folder the command stops first (a
    multirun's sweep folder as its multirun config names it, which is where Hydra's launchers make it)."""
    import subprocess
    import sys
    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(ro)], capture_output=True).returncode:
        pytest.skip("cannot mount a read-only folder here (needs root)")
    try:
        res = subprocess.run([sys.executable, "-m", "ctrl_exp", *run, "sessions=1", "episodes=5", "steps=10",
                              "metrics.n_minus=5", f"results_dir={tmp_path}/s"], cwd=ro, capture_output=True,
                             text=True, timeout=120)
    finally:
        subprocess.run(["umount", str(ro)], capture_output=True)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert res.stderr.startswith(f"error: {key}=") and "read-only" in res.stderr
    assert not (tmp_path / "s").exists()


def test_no_progress_bars_when_output_is_not_a_terminal(tmp_path):
    from .helpers import cli
    res = cli(["agent=ql", "sessions=2", "episodes=30", "steps=50", "metrics.n_minus=30", "robustness.setups=2",
               f"results_dir={tmp_path}/s"], cwd=tmp_path)  # progress=true, the default; stderr is a pipe
    assert res.returncode == 0, res.stderr
    assert "%|" not in res.stderr and "\r" not in res.stderr + res.stdout
    assert res.stdout.startswith("computed QL")


def test_empty_meta_json_is_one_line_in_the_runner(tmp_path):
    args = ["agent=ql", *TINY, f"results_dir={tmp_path}/s"]
    (d,) = _run(args)
    (d / "meta.json").write_text("{}")
    with pytest.raises(store.StoreError, match="meta.json: 2 bytes where its manifest says"):
        _run(args)
    store.write_manifest(d)  # a meta.json its manifest lists (a writer's bug): its keys are checked when read
    with pytest.raises(store.StoreError, match="meta.json: lacks the keys"):
        _run(args)


_DROPPED_IN_CALLBACK = r"""
import ctypes, sys
import ctrl_exp.session as session
from ctrl_exp.__main__ import cli

real = session.train

def raise_interrupt():
    raise KeyboardInterrupt

def train(*args, **kwargs):  # as a Ctrl-C that lands in llvmlite's callback while numba loads the kernel
    out = real(*args, **kwargs)
    ctypes.CFUNCTYPE(None)(raise_interrupt)()  # called from C: Python prints the exception and drops it
    return out

session.train = train
sys.argv = ["ctrl_exp", *sys.argv[1:]]
cli()
"""


def test_ctrl_c_dropped_in_a_ctypes_callback_still_stops_the_run(tmp_path):
    """A KeyboardInterrupt raised inside a ctypes callback (numba compiling or loading the kernel calls back into
    Python from C) is printed by Python as 'Exception ignored' and dropped, and the run went on and exited 0 (seen
    once in CI). It is kept and raised at the runner's next check: status 130, the one line, nothing stored."""
    import subprocess
    import sys

    results = tmp_path / "s"
    proc = subprocess.run([sys.executable, "-c", _DROPPED_IN_CALLBACK, "agent=ql", *TINY, "jobs=1",
                           f"results_dir={results}", f"hydra.run.dir={tmp_path}/h"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("interrupted:")
    assert not [p for p in results.iterdir() if not p.name.startswith(".")]


def test_interrupts_keep_only_keyboard_interrupts_and_only_within():
    """Python's own report of any other unraisable exception stays as it is; after the command (cli() called in a
    notebook), Python's hook is back and nothing kept is raised in a later call."""
    import subprocess
    import sys

    code = ("import ctypes, sys\nfrom ctrl_exp import interrupts\nbefore = sys.unraisablehook\n"
            "def bad():\n    raise ValueError('mine')\n"
            "def stop():\n    raise KeyboardInterrupt\n"
            "with interrupts.kept():\n    ctypes.CFUNCTYPE(None)(bad)()\n    ctypes.CFUNCTYPE(None)(stop)()\n"
            "interrupts.check()\n"  # left behind: nothing kept, Python's hook back
            "assert sys.unraisablehook is before\nprint('went on')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == "went on\n"
    assert "Exception ignored" in proc.stderr and "ValueError: mine" in proc.stderr


@pytest.mark.parametrize("cells, needle", [
    # a cell's own override its set-up does not read: refused, as on the command line, never dropped
    ('[{agent: ql, set: ["+learner.tau=0.5"]}]', "error: +learner.tau=0.5 in grid[0].set is not allowed: grid[0]'s "
                                                 "set-up does not read it; expected learner=dqn"),
    ('[{agent: ql, set: ["learner.tau=0.5"]}]', "error: learner.tau=0.5 in grid[0].set is not allowed: grid[0]'s "
                                                "set-up does not read it; expected learner=dqn"),
    ('[{agent: ql}, {agent: ctql, set: ["+tutor.pump_gain=2"]}]', "error: +tutor.pump_gain=2 in grid[1].set is not "
                                                                  "allowed: grid[1]'s set-up does not read it"),
    ('[{agent: ql, set: ["+agent.state_threshold=0.5"]}]', "grid[0]'s set-up does not read it; expected agent=ctql"),
    ('[{agent: ql, set: ["reward.nope=1"]}]', "error: reward.nope=1 in grid[0].set is not allowed: grid[0]'s set-up "
                                              "does not read it; expected a key the distance reward reads here: "
                                              "['name', 'prize', 'prize_radius', 'velocity_weight']"),
])
def test_a_grid_cells_own_override_that_its_set_up_does_not_read_is_refused_naming_the_cell(cells, needle, capsys,
                                                                                            tmp_path):
    err = _refused([f"grid={cells}", f"results_dir={tmp_path}/never"], capsys)
    assert needle in err, err
    assert not (tmp_path / "never").exists()


def test_a_grid_cells_own_override_that_its_set_up_reads_is_taken(tmp_path):
    from ctrl_exp.config import setup_configs

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        overrides = ['grid=[{agent: ctql, tutor: energy, set: ["tutor.switch_angle=0.3"]}, {agent: ql, learner: dqn, '
                     'set: ["learner.tau=0.5"]}]']
        (energy, dqn) = setup_configs(compose(config_name="config", overrides=overrides), overrides)
    assert energy["tutor"]["switch_angle"] == 0.3 and dqn["learner"]["tau"] == 0.5
