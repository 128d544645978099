"""Tree files: every error kind names file and line; remapping, includes, subtrees, typed overrides."""

from __future__ import annotations

import argparse
import textwrap
import threading
import time
from pathlib import Path

import py_trees
import pytest
from py_trees.common import Status

from behaviours.generic import StatusQueue
from visograsp_bt.cli import tree_cmd
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.builtin_nodes import ConcurrentNode
from visograsp_bt.executive.clock import SimClock
from visograsp_bt.executive.loader import LoadedTree, load_tree, parse_set_args
from visograsp_bt.executive.tree_file import TreeFileError

VALID = """\
# A small valid tree: set a flag, wait, check the flag.
tree: small
parameters:
  wait_s: 0.2
  flag_key: done
  tries: 2
  verbose: false
blackboard:
  done: false
root:
  Sequence:
    name: Root
    memory: true
    children:
      - SetBlackboard: {name: Mark, key: "${flag_key}", value: true}
      - WaitSimTime: {name: Wait, duration_s: "${wait_s}"}
      - CheckBlackboardFlag: {name: Check, key: done}
"""


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def tick_to_end(tree: LoadedTree, limit: int = 20) -> list[Status]:
    """Tick a loaded tree on a sim clock (0.1 s per tick) until it finishes or ``limit`` ticks."""
    for key, value in tree.initial_blackboard.items():
        py_trees.blackboard.Blackboard.set("/" + key, value)
    clock = SimClock()
    bt = py_trees.trees.BehaviourTree(tree.root)
    bt.setup(clock=clock)
    statuses = []
    for _ in range(limit):
        bt.tick()
        statuses.append(bt.root.status)
        clock.advance(0.1)
        if bt.root.status != Status.RUNNING:
            break
    return statuses


def assert_error_at(path: Path, line: int, *fragments: str) -> None:
    with pytest.raises(TreeFileError) as info:
        load_tree(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert info.value.line == line
    for fragment in fragments:
        assert fragment in message, message


def test_valid_tree_loads_with_metadata_and_runs(tmp_path: Path) -> None:
    tree = load_tree(write(tmp_path, "small.yaml", VALID))
    assert tree.name == "small"
    assert tree.description.startswith("A small valid tree")
    assert tree.parameters == {"wait_s": 0.2, "flag_key": "done", "tries": 2, "verbose": False}
    assert [leaf.path for leaf in tree.leaves] == ["Root/Mark", "Root/Wait", "Root/Check"]
    assert tree.leaves[0].writes["done"] == "done"
    assert tree.leaves[2].where.line == 17
    # Expect: RUNNING while waiting 0.2 s (ticks at 0.0, 0.1), SUCCESS at t = 0.2
    assert tick_to_end(tree) == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]


def test_yaml_syntax_error_names_line(tmp_path: Path) -> None:
    path = write(tmp_path, "bad.yaml", "root:\n  Sequence:\n    memory: true\n    children: [a, b\n")
    with pytest.raises(TreeFileError) as info:
        load_tree(path)
    assert "YAML syntax error" in str(info.value) and info.value.line is not None
    assert str(info.value).startswith(f"{path}:")


def test_unknown_type_lists_known_types_and_closest_match(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "t.yaml",
        """\
        root:
          Sequence:
            memory: false
            children:
              - CheckBlackbordFlag: {key: x}
        """,
    )
    assert_error_at(
        path,
        5,
        "unknown node type 'CheckBlackbordFlag'",
        "did you mean 'CheckBlackboardFlag'",
        "Known types:",
        "WaitSimTime",
    )


def test_missing_and_extra_and_mistyped_parameters(tmp_path: Path) -> None:
    missing = write(tmp_path, "m.yaml", "root:\n  Sequence:\n    children: [StatusQueue]\n")
    assert_error_at(missing, 2, "missing parameter 'memory'")
    extra = write(tmp_path, "e.yaml", "root:\n  WaitSimTime:\n    duration_s: 1.0\n    speed: 3\n")
    assert_error_at(extra, 4, "unknown parameter 'speed'", "duration_s")
    typed = write(tmp_path, "w.yaml", "root:\n  WaitSimTime:\n    duration_s: soon\n")
    assert_error_at(typed, 3, "parameter 'duration_s' must be float", "'soon'")
    bool_for_int = write(
        tmp_path, "b.yaml", "root:\n  Retry:\n    num_failures: true\n    child: StatusQueue\n"
    )
    assert_error_at(bool_for_int, 3, "must be int")
    literal = write(tmp_path, "l.yaml", "root:\n  Parallel:\n    policy: all\n    children: [StatusQueue]\n")
    assert_error_at(literal, 3, "must be one of", "'success_on_all'")


def test_unknown_blackboard_key_and_port(tmp_path: Path) -> None:
    unread = write(
        tmp_path,
        "k.yaml",
        """\
        blackboard:
          done: false
        root:
          Sequence:
            memory: true
            children:
              - SetBlackboard: {key: grasp_count, value: 1}
              - ErrorCodesPresent: {codes: [NO_GRASP], inputs: {code: grasp_eror}}
        """,
    )
    assert_error_at(unread, 8, "unknown blackboard key 'grasp_eror'", "port 'code'")
    port = write(
        tmp_path, "p.yaml", "root:\n  ErrorCodesPresent:\n    codes: [NO_IK]\n    inputs: {error_code: x}\n"
    )
    assert_error_at(port, 4, "inputs names unknown port 'error_code'; ports: code")
    guard = write(tmp_path, "g.yaml", "root:\n  Guard:\n    key: armed\n    child: StatusQueue\n")
    assert_error_at(guard, 2, "unknown blackboard key 'armed'")
    assert load_tree(guard, provided_keys={"armed"}).root.name == "Guard"


def test_structure_errors(tmp_path: Path) -> None:
    no_child = write(tmp_path, "d.yaml", "root:\n  Inverter:\n    name: Not\n")
    assert_error_at(no_child, 2, "needs exactly one 'child:'")
    twins = write(
        tmp_path,
        "n.yaml",
        "root:\n  Selector:\n    memory: false\n    children: [StatusQueue, StatusQueue]\n",
    )
    assert_error_at(twins, 4, "named 'StatusQueue'", "unique 'name:'")
    two_keys = write(
        tmp_path, "two.yaml", "root:\n  Inverter: {child: StatusQueue}\n  Sequence: {memory: true}\n"
    )
    assert_error_at(two_keys, 2, "exactly one key (its type)", "['Inverter', 'Sequence']")
    bad_code = write(tmp_path, "c.yaml", "root:\n  ErrorCodesPresent: {codes: [NO_SUCH_CODE]}\n")
    assert_error_at(bad_code, 2, "unknown error code", "NO_GRASP")
    undefined = write(tmp_path, "u.yaml", "root:\n  WaitSimTime: {duration_s: '${budget}'}\n")
    assert_error_at(undefined, 2, "unknown parameter '${budget}'")


def test_include_cycle_and_missing_include(tmp_path: Path) -> None:
    a = write(tmp_path, "a.yaml", "root:\n  Inverter:\n    child: {include: b.yaml}\n")
    write(tmp_path, "b.yaml", "root:\n  Inverter:\n    child:\n      include: a.yaml\n")
    with pytest.raises(TreeFileError) as info:
        load_tree(tmp_path / "b.yaml")
    assert str(info.value) == f"{a}:3: include cycle: b.yaml -> a.yaml -> b.yaml"
    missing = write(tmp_path, "m.yaml", "root:\n  Inverter:\n    child: {include: nowhere.yaml}\n")
    assert_error_at(missing, 3, "included file not found: nowhere.yaml")
    subtree_cycle = write(
        tmp_path,
        "s.yaml",
        """\
        subtrees:
          Loop:
            Inverter:
              child: {subtree: Loop}
        root: {subtree: Loop}
        """,
    )
    assert_error_at(subtree_cycle, 4, "subtree cycle: Loop -> Loop")


def test_includes_and_named_subtrees_merge_parameters(tmp_path: Path) -> None:
    write(
        tmp_path,
        "lib.yaml",
        """\
        # Library of reusable pieces.
        parameters:
          settle_s: 0.1
          wait_s: 9.0
        subtrees:
          Settle:
            WaitSimTime: {name: Settle, duration_s: "${settle_s}"}
        """,
    )
    main = write(
        tmp_path,
        "main.yaml",
        """\
        parameters:
          wait_s: 0.2
        subtrees:
          Twice:
            Repeat:
              name: Twice
              num_success: 2
              child: {include: {file: lib.yaml, subtree: Settle}}
        root:
          Sequence:
            name: Root
            memory: true
            children:
              - subtree: Twice
              - subtree: {ref: Twice, name: AgainTwice}
              - WaitSimTime: {name: Wait, duration_s: "${wait_s}"}
        """,
    )
    tree = load_tree(main)
    assert tree.parameters == {"wait_s": 0.2, "settle_s": 0.1}  # the including file's default wins
    paths = [leaf.path for leaf in tree.leaves]
    assert paths == ["Root/Twice/Settle", "Root/AgainTwice/Settle", "Root/Wait"]
    assert tree.leaves[0].where.file.name == "lib.yaml" and tree.leaves[0].where.line == 7
    # Expect: a Settle is RUNNING at its start and SUCCESS 0.1 s later, twice per Repeat. Ticks 1-4: Twice
    # (Repeat SUCCESS on 4); AgainTwice starts in tick 4 and succeeds on 7; Wait starts in 7, SUCCESS on 9
    statuses = tick_to_end(tree, limit=30)
    assert statuses == [Status.RUNNING] * 8 + [Status.SUCCESS]


def test_remapping_connects_ports_to_keys(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "r.yaml",
        """\
        root:
          Sequence:
            name: Root
            memory: true
            children:
              - StatusQueue: {name: Fails, queue: [FAILURE], outputs: {error_code: first_error}}
        """,
    )
    tree = load_tree(path)
    assert tree.leaves[0].writes["error_code"] == "first_error"
    assert "first_error" in tree.initial_blackboard and "error_code" not in tree.initial_blackboard
    # Expect: the stub fails on its first tick and writes its code to the remapped key
    assert tick_to_end(tree) == [Status.FAILURE]
    assert py_trees.blackboard.Blackboard.get("/first_error").name == "UNKNOWN"


def test_set_overrides_are_typed_by_the_default(tmp_path: Path) -> None:
    path = write(tmp_path, "small.yaml", VALID)
    tree = load_tree(path, overrides=parse_set_args(["wait_s=1", "tries=3", "verbose=true", "flag_key=ok"]))
    assert tree.parameters == {"wait_s": 1.0, "tries": 3, "verbose": True, "flag_key": "ok"}
    assert isinstance(tree.parameters["wait_s"], float)
    assert tree.leaves[1].params.duration_s == 1.0
    with pytest.raises(UserInputError, match="expected an integer"):
        load_tree(path, overrides={"tries": "2.5"})
    with pytest.raises(UserInputError, match="has no parameter 'q_max'.*wait_s"):
        load_tree(path, overrides={"q_max": "0.7"})
    with pytest.raises(UserInputError, match="expected NAME=VALUE"):
        parse_set_args(["wait_s"])


def test_tree_show_prints_tree_and_exits_2_on_bad_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = argparse.ArgumentParser()
    tree_cmd.register(parser.add_subparsers())
    good = write(tmp_path, "small.yaml", VALID)
    args = parser.parse_args(
        ["tree", "show", str(good), "--set", "wait_s=0.5", "--dot", str(tmp_path / "t.svg")]
    )
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "--> Wait" in out and "wait_s = 0.5  (default 0.2)" in out and "reads:  done" in out
    assert (tmp_path / "t.svg").exists() or (tmp_path / "t.dot").read_text().startswith("digraph")
    bad = write(tmp_path, "bad.yaml", "root:\n  Sequense: {memory: true, children: [StatusQueue]}\n")
    args = parser.parse_args(["tree", "show", str(bad)])
    assert args.func(args) == 2
    assert capsys.readouterr().err.startswith(f"visograsp: {bad}:2: unknown node type 'Sequense'")


def test_parallel_ticks_every_child_every_tick_by_default(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "p.yaml",
        """\
        root:
          Parallel:
            name: Root
            policy: success_on_selected
            selected: [Wait]
            children:
              - StatusQueue: {name: Observe, eventually: SUCCESS}
              - WaitSimTime: {name: Wait, duration_s: 0.2}
        """,
    )
    tree = load_tree(path)
    # Expect: RUNNING, RUNNING, SUCCESS when Wait succeeds; Observe is ticked on all three ticks
    assert tick_to_end(tree) == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    observe = tree.root.children[0]
    assert isinstance(observe, StatusQueue) and observe.ticks == 3


def test_tree_types_documents_parameters_and_ports(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    tree_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["tree", "types", "WaitSimTime", "ErrorCodesPresent"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "duration_s: float >= 0 (required) -- How long to wait (s of run time)." in out
    assert "code: ErrorCode [key error_code]" in out and "error_msg: str" in out
    args = parser.parse_args(["tree", "types", "Wait"])
    assert args.func(args) == 2 and "did you mean" in capsys.readouterr().err


RECOVERY = """\
root:
  RecoveryNode:
    name: Root
    num_retries: 2
    children:
      - StatusQueue: {name: Main, queue: [FAILURE, RUNNING, FAILURE, FAILURE], eventually: SUCCESS}
      - StatusQueue: {name: Recover, queue: [RUNNING, SUCCESS], eventually: SUCCESS}
"""


def test_recovery_node_retries_main_after_each_successful_recovery(tmp_path: Path) -> None:
    tree = load_tree(write(tmp_path, "r.yaml", RECOVERY))
    main, recover = tree.root.children
    # tick 1: main fails -> recovery RUNNING; 2: recovery succeeds -> main restarts next tick;
    # 3: main RUNNING; 4: main fails -> recovery succeeds at once; 5: main fails after 2 recoveries
    assert tick_to_end(tree) == [Status.RUNNING] * 4 + [Status.FAILURE]
    assert isinstance(main, StatusQueue) and isinstance(recover, StatusQueue)
    assert main.ticks == 4 and recover.ticks == 3


def test_recovery_node_fails_when_the_recovery_fails_and_passes_main_success(tmp_path: Path) -> None:
    failing = RECOVERY.replace("queue: [RUNNING, SUCCESS], eventually: SUCCESS", "queue: [FAILURE]")
    assert tick_to_end(load_tree(write(tmp_path, "f.yaml", failing))) == [Status.FAILURE]
    ok = RECOVERY.replace("queue: [FAILURE, RUNNING, FAILURE, FAILURE]", "queue: [RUNNING]")
    assert tick_to_end(load_tree(write(tmp_path, "ok.yaml", ok))) == [Status.RUNNING, Status.SUCCESS]
    extra = "      - StatusQueue: {name: Extra}\n      - StatusQueue: {name: Recover"
    three = RECOVERY.replace("      - StatusQueue: {name: Recover", extra)
    assert_error_at(write(tmp_path, "three.yaml", three), 2, "RecoveryNode 'Root'", "exactly two children")


def test_tree_show_knows_what_run_provides_and_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from visograsp_bt import REPO_ROOT

    parser = argparse.ArgumentParser()
    tree_cmd.register(parser.add_subparsers())
    for name in ("viso_grasp", "no_fusion", "init_view", "top_down", "breyer_nbv"):
        args = parser.parse_args(["tree", "show", str(REPO_ROOT / "trees" / f"{name}.yaml")])
        assert args.func(args) == 0, capsys.readouterr().err
        assert f"Tree '{name}'" in capsys.readouterr().out
    args = parser.parse_args(["tree", "show", str(REPO_ROOT / "trees" / "no_fusion.yaml"), "--json"])
    assert args.func(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["tree"] == "no_fusion" and data["parameters"]["kappa_criterion"] is False
    by_path = {n["path"]: n for n in data["nodes"]}
    root = {"path": "FetchTarget", "type": "Selector", "parameters": {"memory": False}}
    assert by_path["FetchTarget"] == root
    recovery = next(n for p, n in by_path.items() if p.endswith("/SeekWithRecovery"))
    assert recovery["type"] == "RecoveryNode" and recovery["parameters"] == {"num_retries": 12}
    fuse = next(n for p, n in by_path.items() if p.endswith("/FuseGrasps"))
    assert fuse["parameters"]["fuse"] is False
    assert fuse["ports"]["outputs"]["grasp_quality"] == "grasp_quality"
    assert fuse["ports"]["inputs"]["frame"] == "frame"
    assert fuse["where"].startswith(str(REPO_ROOT / "trees" / "common.yaml"))


def test_the_format_example_loads(tmp_path: Path) -> None:
    from visograsp_bt import REPO_ROOT

    text = (REPO_ROOT / "trees" / "FORMAT.md").read_text(encoding="utf-8")
    example = text.split("## A complete example", 1)[1].split("```yaml\n", 1)[1].split("```", 1)[0]
    for library in ("common.yaml", "grasp_and_release.yaml"):
        text = (REPO_ROOT / "trees" / library).read_text(encoding="utf-8")
        (tmp_path / library).write_text(text, encoding="utf-8")
    path = write(tmp_path, "grasp_with_retry.yaml", example)
    tree = load_tree(path, provided_keys=("target_label", "view_center"))
    assert tree.name == "grasp_with_retry" and tree.description.startswith("Perceive")
    types = {leaf.type for leaf in tree.leaves}
    assert types >= {"CaptureFrame", "SelectGrasp", "ExecuteGrasp", "ReleaseObject"}


CONCURRENT = """\
root:
  Concurrent:
    name: Root
    children:
      - StatusQueue: {name: Perceive, queue: [RUNNING, RUNNING], eventually: SUCCESS}
      - StatusQueue: {name: Generate, eventually: SUCCESS}
"""


def test_concurrent_succeeds_when_all_did_and_does_not_retick_finished_children(tmp_path: Path) -> None:
    tree = load_tree(write(tmp_path, "c.yaml", CONCURRENT))
    perceive, generate = tree.root.children
    assert tick_to_end(tree) == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert isinstance(perceive, StatusQueue) and isinstance(generate, StatusQueue)
    assert perceive.ticks == 3 and generate.ticks == 1  # Generate succeeded on tick 1 and was left alone


def test_concurrent_fails_as_soon_as_a_child_fails_and_stops_the_running_ones(tmp_path: Path) -> None:
    failing = CONCURRENT.replace("Generate, eventually: SUCCESS", "Generate, queue: [FAILURE]")
    tree = load_tree(write(tmp_path, "f.yaml", failing))
    assert tick_to_end(tree) == [Status.FAILURE]
    perceive, generate = tree.root.children
    assert perceive.status == Status.INVALID and generate.status == Status.FAILURE
    assert py_trees.blackboard.Blackboard.get("/error_code").name == "UNKNOWN"


class _MeetsTheOther(py_trees.behaviour.Behaviour):
    """SUCCESS once every child of the test's Concurrent node is inside its update at the same time."""

    def __init__(self, name: str, barrier: threading.Barrier) -> None:
        super().__init__(name=name)
        self.barrier = barrier
        self.thread = ""

    def update(self) -> Status:
        self.thread = threading.current_thread().name
        self.barrier.wait()  # ticked one after the other, the first would wait for ever (timeout: broken)
        return Status.SUCCESS


def test_concurrent_ticks_its_children_at_the_same_time_on_different_threads() -> None:
    barrier = threading.Barrier(3, timeout=10.0)
    children = [_MeetsTheOther(f"child{i}", barrier) for i in range(3)]
    root = ConcurrentNode(name="Root", children=children)
    visited: list[str] = []
    bt = py_trees.trees.BehaviourTree(root)
    bt.visitors.append(_NameVisitor(visited))
    bt.tick()
    assert root.status == Status.SUCCESS
    assert children[0].thread == threading.current_thread().name  # the first child runs on the tick thread
    assert len({c.thread for c in children}) == 3
    assert visited == ["child0", "child1", "child2", "Root"]  # visitors see child order, then the node


def test_concurrent_nodes_inside_a_concurrent_node_all_run_at_once() -> None:
    barrier = threading.Barrier(10, timeout=10.0)
    inner = [
        ConcurrentNode(name=f"inner{k}", children=[_MeetsTheOther(f"c{k}{i}", barrier) for i in range(2)])
        for k in range(5)
    ]
    root = ConcurrentNode(name="Root", children=inner)
    py_trees.trees.BehaviourTree(root).tick()  # a broken barrier (threads held up) raises here
    assert root.status == Status.SUCCESS


class _NameVisitor(py_trees.visitors.VisitorBase):
    def __init__(self, names: list[str]) -> None:
        super().__init__(full=True)
        self.names = names

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        self.names.append(behaviour.name)


def test_concurrent_children_must_not_share_a_key_one_of_them_writes(tmp_path: Path) -> None:
    shared = """\
    root:
      Concurrent:
        name: Root
        children:
          - SetBlackboard: {name: Mark, key: done, value: true}
          - Sequence:
              name: Later
              memory: true
              children:
                - StatusQueue: {name: Wait}
                - CheckBlackboardFlag: {name: Check, key: done}
    """
    assert_error_at(write(tmp_path, "s.yaml", shared), 2, "Concurrent 'Root'", "'Mark' and 'Later'", "'done'")
    independent = shared.replace("CheckBlackboardFlag: {name: Check, key: done}", "StatusQueue: {name: C}")
    assert tick_to_end(load_tree(write(tmp_path, "i.yaml", independent))) == [Status.SUCCESS]


class _Raises(py_trees.behaviour.Behaviour):
    def update(self) -> Status:
        raise RuntimeError("backend down")


class _Slow(py_trees.behaviour.Behaviour):
    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.finished = False

    def update(self) -> Status:
        time.sleep(0.3)
        self.finished = True
        return Status.SUCCESS


def test_an_exception_in_a_concurrent_child_propagates_after_the_others_have_finished() -> None:
    slow = _Slow("Slow")
    bt = py_trees.trees.BehaviourTree(ConcurrentNode(name="Root", children=[_Raises("Raises"), slow]))
    with pytest.raises(RuntimeError, match="backend down"):
        bt.tick()
    assert slow.finished  # nothing of the tick still runs when the runner handles the error
