"""The README, the changelog and the pages under docs/ are checked as code.

- every relative link resolves: its file exists and its ``#anchor`` is a heading of that
  file, slugged as GitHub does;
- every ```python block runs (in a fresh namespace, in a temporary directory); a block
  fenced ```python no-run (only for a long job, such as a training run) is compiled and
  its imports run; the README's quick start prints ``True``;
- the env card of docs/env.md is the docstring of uav_nav_gym/env.py;
- CITATION.cff is valid YAML with CFF 1.2.0's required keys and pyproject.toml's version.
"""

from __future__ import annotations

import ast
import importlib.util
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted(
    [ROOT / "README.md", ROOT / "CHANGELOG.md", *(ROOT / "docs").glob("*.md")],
    key=lambda path: path.relative_to(ROOT).as_posix(),
)
NO_RUN = "no-run"

_FENCE = re.compile(
    r"^(?P<fence>```+|~~~+)(?P<info>[^\n]*)\n(?P<body>.*?)^(?P=fence)[ \t]*$", re.M | re.S
)
_INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HEADING = re.compile(r"^(#{1,6})[ \t]+(.+?)[ \t]*#*[ \t]*$", re.M)


def _relative(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _without_code(text: str) -> str:
    """The text with fenced blocks and inline code spans blanked out (links in code are
    not links)."""
    text = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    return _INLINE_CODE.sub("", text)


def github_slug(heading: str) -> str:
    """GitHub's anchor for a heading: the rendered text, lower case, every character but
    letters, digits, spaces, hyphens and underscores dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"<[^>]+>", "", text)  # inline HTML
    text = text.replace("`", "").replace("*", "")
    text = text.lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file, repeats numbered -1, -2 as on GitHub."""
    seen: dict[str, int] = {}
    found = set()
    text = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), path.read_text())
    for match in _HEADING.finditer(text):
        slug = github_slug(match.group(2))
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        found.add(slug if count == 0 else f"{slug}-{count}")
    return found


def relative_links(path: Path) -> list[str]:
    targets = _LINK.findall(_without_code(path.read_text()))
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I)]


@dataclass(frozen=True)
class Block:
    path: Path
    line: int
    info: str
    code: str

    @property
    def id(self) -> str:
        return f"{_relative(self.path)}:{self.line}"


def python_blocks(path: Path) -> list[Block]:
    text = path.read_text()
    blocks = []
    for match in _FENCE.finditer(text):
        words = match.group("info").split()
        if words and words[0] == "python":
            line = text.count("\n", 0, match.start()) + 1
            blocks.append(Block(path, line, " ".join(words[1:]), match.group("body")))
    return blocks


BLOCKS = [block for page in PAGES for block in python_blocks(page)]


# ---------------------------------------------------------------- the link checker itself


def test_github_slug_matches_githubs_anchors():
    # Anchors as github.com renders them for these headings.
    assert github_slug("The `speed` suite: where each pilot breaks") == (
        "the-speed-suite-where-each-pilot-breaks"
    )
    apf = "APF (the paper's baseline, after Garibeh et al. 2022): `planners/apf.py`"
    assert github_slug(apf) == "apf-the-papers-baseline-after-garibeh-et-al-2022-plannersapfpy"
    assert github_slug("[0.3.0] - 2026-12-21") == "030---2026-12-21"
    assert github_slug("Install") == "install"


def test_anchors_number_repeated_headings(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# A\n## Notes\n```\n# not a heading\n```\n## Notes\n### Notes\n")
    assert anchors(page) == {"a", "notes", "notes-1", "notes-2"}


def test_links_in_code_are_not_links(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[a](a.md) `[b](b.md)` ![c](c.png) [d](https://x.org/d)\n```\n[e](e.md)\n```\n")
    assert relative_links(page) == ["a.md", "c.png"]


# ---------------------------------------------------------------- the pages


def test_every_page_is_checked():
    names = {_relative(page) for page in PAGES}
    assert {"README.md", "CHANGELOG.md", "docs/env.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=_relative)
def test_every_relative_link_resolves(page):
    broken = []
    for target in relative_links(page):
        file_part, _, anchor = target.partition("#")
        linked = (page.parent / file_part).resolve() if file_part else page
        if not linked.exists():
            broken.append(f"{target}: no file {linked}")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(f"{target}: no heading with the anchor #{anchor} in {linked.name}")
    assert not broken, f"{_relative(page)} has broken links:\n" + "\n".join(broken)


def test_readme_stays_a_front_page():
    lines = (ROOT / "README.md").read_text().count("\n")
    assert lines <= 220, f"README.md has {lines} lines; move the detail to a page under docs/"


def test_blocks_are_marked_only_with_known_words():
    unknown = [block.id for block in BLOCKS if block.info not in ("", NO_RUN)]
    assert not unknown, f"python blocks with an info string other than {NO_RUN!r}: {unknown}"


@pytest.mark.parametrize("block", BLOCKS, ids=lambda block: block.id)
def test_python_block_runs(block, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if block.info == NO_RUN:
        tree = ast.parse(block.code, filename=block.id)
        imports = [node for node in tree.body if isinstance(node, (ast.Import, ast.ImportFrom))]
        code = compile(ast.Module(body=imports, type_ignores=[]), block.id, "exec")
    else:
        code = compile(block.code, block.id, "exec")
    exec(code, {"__name__": "__docs__"})


def test_quick_start_flies_to_the_goal(capsys):
    readme = ROOT / "README.md"
    text = readme.read_text()
    start = text.index("## Quick start")
    quick = [b for b in python_blocks(readme) if b.line > text.count("\n", 0, start)]
    assert quick and not quick[0].info, "no runnable python block under 'Quick start'"
    exec(compile(quick[0].code, quick[0].id, "exec"), {"__name__": "__docs__"})
    assert capsys.readouterr().out.strip() == "True"


# ---------------------------------------------------------------- generated and metadata


def _env_card_module():
    spec = importlib.util.spec_from_file_location("env_card", ROOT / "docs" / "env_card.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_env_card_is_the_env_docstring():
    env_card = _env_card_module()
    page = (ROOT / "docs" / "env.md").read_text()
    assert env_card.render(page) == page, (
        "docs/env.md's env card differs from the docstring of uav_nav_gym/env.py; "
        "run: python docs/env_card.py"
    )
    # Independently of the converter: every section of the docstring is a heading of the page.
    import uav_nav_gym.env

    sections = re.findall(r"^## (.+)$", uav_nav_gym.env.__doc__, re.M)
    assert {"Action Space", "Observation Space", "Version History"} <= set(sections)
    assert {github_slug(s) for s in sections} <= anchors(ROOT / "docs" / "env.md")


def test_env_card_converts_the_docstring_roles():
    env_card = _env_card_module()
    text = env_card.docstring_to_markdown(
        "Summary.\n\n``Box`` from :mod:`uav_nav_gym.actions`, "
        ":class:`~uav_nav_gym.config.WindConfig`."
    )
    assert text == "Summary.\n\n`Box` from `uav_nav_gym.actions`, `WindConfig`.\n"


def test_citation_is_valid_and_carries_the_package_version():
    yaml = pytest.importorskip("yaml")
    tomllib = pytest.importorskip("tomllib")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    required = {"cff-version", "message", "title", "authors"}
    assert required <= citation.keys(), f"CITATION.cff lacks {required - citation.keys()}"
    assert citation["cff-version"] == "1.2.0"
    assert citation["authors"] and all(
        "name" in a or "family-names" in a for a in citation["authors"]
    )
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", str(citation["date-released"]))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert str(citation["version"]) == project["version"], (
        f"CITATION.cff says version {citation['version']}, pyproject.toml "
        f"{project['version']}: bump both together (and add the release to CHANGELOG.md)"
    )
    license = project["license"]  # an SPDX string, or the older {text = ...} table
    assert citation["license"] == (license["text"] if isinstance(license, dict) else license)
    (paper,) = citation["references"]
    assert paper["year"] == 2024
    assert paper["title"] == (
        "Model Predictive Control for Optimal Motion Planning of Unmanned Aerial Vehicles"
    )
    assert all("name" in a or "family-names" in a for a in paper["authors"])


def test_changelog_has_the_packages_version():
    tomllib = pytest.importorskip("tomllib")
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    changelog = (ROOT / "CHANGELOG.md").read_text()
    heading = rf"^## \[{re.escape(version)}\] - \d{{4}}-\d{{2}}-\d{{2}}$"
    assert re.search(heading, changelog, re.M), (
        f"CHANGELOG.md has no heading '## [{version}] - YYYY-MM-DD' for pyproject.toml's version"
    )


def test_env_page_figures_are_the_configs_defaults():
    """The hand-written part of docs/env.md states defaults; each is checked against the
    config (a phrase edited on the page must be edited here too)."""
    import math

    from uav_nav_gym.config import preset, robust_training_config

    page = (ROOT / "docs" / "env.md").read_text()
    default = preset("default")
    robust = robust_training_config()
    vehicle, lidar, reward, forest = default.vehicle, default.lidar, default.reward, default.forest
    claims = {
        "roll/pitch `a * 35 deg`": math.isclose(math.degrees(vehicle.max_tilt), 35.0),
        "yaw rate `a * 1.5 rad/s`": vehicle.max_yaw_rate == 1.5,
        "(tau_att = 0.05 s)": vehicle.attitude_time_constant == 0.05,
        "RK4 at 100 Hz inside each 0.1 s control period": (
            default.physics_rate == 100.0 and default.control_period == 0.1
        ),
        "16 channels over +-15 deg elevation x 90 azimuth bins = 1,440 rays, range 3 m": (
            lidar.channels == 16
            and math.isclose(math.degrees(lidar.elevation_fov), 15.0)
            and lidar.azimuth_bins == 90
            and lidar.channels * lidar.azimuth_bins == 1440
            and lidar.max_range == 3.0
        ),
        "optional Gaussian range noise and dropout (off by default)": (
            lidar.range_noise_std == 0.0 and lidar.dropout == 0.0
        ),
        "the goal radius is 0.5 m, the time limit 120 s": (
            default.goal_radius == 0.5 and default.time_limit == 120.0
        ),
        "`progress` (+1 per metre": reward.progress == 1.0,
        "`success` (+10)": reward.success == 10.0,
        "`collision` (-10,": reward.collision == 10.0,
        "`control_effort` (-0.01 norm(action)^2)": reward.control_effort == 0.01,
        "`proximity` (-0.1 at contact, falling linearly to 0 at 0.5 m": (
            reward.proximity == 0.1 and reward.proximity_distance == 0.5
        ),
        "`time`\n(0 by default)": reward.time == 0.0,
        "`speed` (-2 per metre of speed mismatch": reward.speed == 2.0,
        "`energy` (0 by default)": reward.energy == 0.0,
        "`action_rate` (0 by default": reward.action_rate == 0.0,
        "| wind | 0.5 | mean speed U(0, 3) m/s": (
            robust.wind.probability == 0.5 and robust.wind.speed_range == (0.0, 3.0)
        ),
        "| actuation delay | 0.5 | U(0, 100) ms": (
            robust.action_delay_probability == 0.5 and robust.action_delay == (0.0, 0.1)
        ),
        "each within +-30% (fixed bound": (
            robust.mismatch.mass == robust.mismatch.thrust == 0.3
            and robust.mismatch.probability == 0.5
        ),
        "(default 1.0, the paper's v_ref)": default.target_speed == 1.0,
        "| `default` | 30 x 16 m, 0.1 trees/m^2, radius 0.15-0.4 m, height 2-8 m, gap >= 0.9 m": (
            (forest.length, forest.width, forest.density, forest.min_gap) == (30, 16, 0.1, 0.9)
            and forest.radius_range == (0.15, 0.4)
            and forest.height_range == (2.0, 8.0)
        ),
        "ceiling 5 m": default.ceiling == 5.0,
        "| `sparse` | as default, 0.05 trees/m^2 |": preset("sparse").forest.density == 0.05,
        "| `dense` | as default, 0.2 trees/m^2, gap >= 0.8 m |": (
            (preset("dense").forest.density, preset("dense").forest.min_gap) == (0.2, 0.8)
        ),
        "| `paper` | 28 x 14 m, 0.2 trees/m^2": (
            (preset("paper").forest.length, preset("paper").forest.width) == (28, 14)
            and preset("paper").forest.density == 0.2
        ),
        "one fixed forest (seed 2024)": preset("paper").forest.fixed_seed == 2024,
        "size 0.5 m, range 3 m, tau 0.1 s, drag diag(0.5)": (
            2 * preset("paper").vehicle.radius == 0.5
            and preset("paper").lidar.max_range == 3.0
            and preset("paper").control_period == 0.1
            and preset("paper").vehicle.drag == (0.5, 0.5, 0.5)
        ),
    }
    missing = [phrase for phrase in claims if phrase not in page]
    assert not missing, f"docs/env.md no longer says: {missing}; update this test with it"
    wrong = [phrase for phrase, holds in claims.items() if not holds]
    assert not wrong, f"docs/env.md states figures the config does not have: {wrong}"
