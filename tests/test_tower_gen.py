"""Generated towers and routes: they load, are deterministic per seed, use the set's
profiles and climb on the member graph; the `trusstouch tower` commands write them."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from trusstouch.bt.missions import load_mission
from trusstouch.cli.main import main
from trusstouch.sim.tower_gen import (
    HOLD_RANGE,
    TowerGenError,
    generate_route,
    generate_tower,
    route_holds,
)
from trusstouch.sim.tower_graph import REACH_M, member_graph
from trusstouch.sim.truss import Tower, load_tower
from trusstouch.skills.catalogue import Catalogue, CatalogueError

SMALL = Path(__file__).parent / "data" / "small_tower.yaml"


def written(tmp_path: Path, catalogue: Catalogue, text: str, name: str = "t.yaml") -> Tower:
    path = tmp_path / name
    path.write_text(text)
    return load_tower(catalogue, path)


def test_towers_load_are_seeded_and_use_the_set(catalogue: Catalogue, tmp_path: Path) -> None:
    texts = [generate_tower(4, 1.2, 1.0, 3.2, "3", seed, catalogue) for seed in range(6)]
    assert generate_tower(4, 1.2, 1.0, 3.2, "3", 0, catalogue) == texts[0]
    assert len(set(texts)) == len(texts)
    allowed = {m.id for m in catalogue.target_set(3).members}
    legs = set()
    for seed, text in enumerate(texts):
        tower = written(tmp_path, catalogue, text, f"t{seed}.yaml")
        assert tower.id == f"generated-set3-4l-seed{seed}"
        assert {m.member.id for m in tower.members} <= allowed
        assert max(m.end[2] for m in tower.members) == pytest.approx(3.2)
        assert len([m for m in tower.members if m.name.startswith("h")]) == 16
        leg = [m.member for m in tower.members if m.name.startswith("leg")]
        assert len({m.id for m in leg}) == 1  # one profile for every leg
        legs.add(leg[0].id)
        assert {m.roll_deg for m in tower.members} <= {0.0, 45.0, 90.0}
    # Legs: the larger angles and hollow sections of set 3 (L65x65x7, SHS50x50x4).
    assert legs <= {"L65x65x7", "SHS50x50x4"}
    set1 = written(tmp_path, catalogue, generate_tower(2, 1.1, 1.0, 1.6, "1", 3, catalogue))
    assert {m.member.id for m in set1.members} <= {m.id for m in catalogue.target_set(1).members}


def test_bad_tower_parameters(catalogue: Catalogue) -> None:
    with pytest.raises(TowerGenError, match="levels"):
        generate_tower(0, catalogue=catalogue)
    with pytest.raises(TowerGenError, match="base width"):
        generate_tower(3, base_width=3.0, catalogue=catalogue)
    with pytest.raises(TowerGenError, match="panel height"):
        generate_tower(3, height=6.0, catalogue=catalogue)
    with pytest.raises(CatalogueError, match="target set"):
        generate_tower(3, target_set="7", catalogue=catalogue)


@pytest.mark.parametrize("levels", [3, 4, 5])
def test_routes_climb_distinct_graph_neighbours(
    catalogue: Catalogue, tmp_path: Path, levels: int
) -> None:
    tower = written(tmp_path, catalogue, generate_tower(levels, seed=levels, catalogue=catalogue))
    graph = member_graph(tower)
    by_name = {m.name: m for m in tower.members}
    for seed in range(4):
        n = 6 + seed
        text = generate_route(tower, n, seed, "t.yaml")
        assert generate_route(tower, n, seed, "t.yaml") == text
        (tmp_path / "m.yaml").write_text(text)
        mission = load_mission(tmp_path / "m.yaml")
        assert mission.tower_path() == tmp_path / "t.yaml"
        assert mission.start is not None
        assert mission.start.member == "leg0"
        children = mission.tree["sequence"]["children"]
        members = [c["params"]["member"] for c in children]
        assert len(members) == n
        assert len(set(members)) == n
        assert "leg0" not in members
        route = ["leg0", *members]
        assert all(b in graph[a] for a, b in itertools.pairwise(route))
        holds = [(mission.start.member, mission.start.at)] + [
            (c["params"]["member"], c["params"]["at"]) for c in children
        ]
        points = [by_name[m].point(t) for m, t in holds]
        steps = [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(points)]
        assert max(steps) <= REACH_M + 0.01  # every hold within reach of the last (2 dp)
        assert all(HOLD_RANGE[0] <= t <= HOLD_RANGE[1] for _, t in holds[1:])
        assert points[-1][2] > points[0][2] + 0.4  # it goes up
        assert [c["name"] for c in children] == [f"Climb to {m}" for m in members]
        assert children[0]["remap"] == {
            "member": "/inspection/member_1",
            "aoa_deg": "/inspection/aoa_1",
        }
    assert generate_route(tower, 8, 1, "t.yaml") != generate_route(tower, 8, 2, "t.yaml")


def test_route_limits(catalogue: Catalogue) -> None:
    small = load_tower(catalogue, SMALL)
    assert len(route_holds(small, 10, 0)) == 10
    with pytest.raises(TowerGenError, match="needs more than"):
        route_holds(small, len(small.members), 0)
    with pytest.raises(TowerGenError, match="no route of 27"):
        route_holds(small, 27, 0)  # every member but the start: no such walk within reach
    with pytest.raises(TowerGenError, match="no route of 2"):
        route_holds(small, 2, 0, reach_m=0.12)  # nothing 0.15..0.12 m away
    with pytest.raises(TowerGenError, match="at least 1"):
        route_holds(small, 0, 0)
    with pytest.raises(TowerGenError, match="leg7"):
        route_holds(small, 3, 0, start=("leg7", 0.1))


def test_cli_writes_tower_and_mission(
    tmp_path: Path, catalogue: Catalogue, capsys: pytest.CaptureFixture[str]
) -> None:
    tower_file = tmp_path / "towers" / "tower.yaml"
    args = ["--levels", "4", "--base-width", "1.3", "--top-width", "0.9", "--height", "3.0"]
    assert (
        main(["tower", "generate", *args, "--set", "3", "--seed", "5", "--out", str(tower_file)])
        == 0
    )
    assert tower_file.read_text() == generate_tower(4, 1.3, 0.9, 3.0, "3", 5, catalogue)
    mission_file = tmp_path / "missions" / "route.yaml"
    route = ["tower", "route", "--tower", str(tower_file), "--members", "8", "--seed", "0"]
    assert main([*route, "--out", str(mission_file)]) == 0
    mission = load_mission(mission_file)
    assert mission.tower == "../towers/tower.yaml"
    assert mission.tower_path() is not None
    assert load_tower(catalogue, mission.tower_path()).id == "generated-set3-4l-seed5"
    assert len(mission.tree["sequence"]["children"]) == 8
    assert sorted(p.name for p in mission_file.parent.iterdir()) == ["route.yaml"]  # no temp
    capsys.readouterr()
    bad = [
        ["tower", "generate", "--levels", "0", "--out", str(tmp_path / "x.yaml")],
        ["tower", "generate", "--levels", "3", "--set", "9", "--out", str(tmp_path / "x.yaml")],
        [*route[:5], "500", "--out", str(tmp_path / "y.yaml")],
        [
            "tower",
            "route",
            "--tower",
            str(tmp_path / "nope.yaml"),
            "--members",
            "3",
            "--out",
            str(tmp_path / "y.yaml"),
        ],
    ]
    for argv in bad:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("trusstouch: error: "), err
        assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.yaml").exists()
    assert not (tmp_path / "y.yaml").exists()
