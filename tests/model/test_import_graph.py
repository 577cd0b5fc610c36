"""A parameter reaches the integrator through the parameter package and the model only:
``psmeid_ros.params`` imports nothing of the model, the nodes, the tools or the analysis;
the model imports the parameters, never the reverse; and no module reads rclpy's private
parameter overrides."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "psmeid_ros"
#: What the parameter package may import of the suite.
PARAMS_MAY_IMPORT = ("psmeid_ros.errors", "psmeid_ros.interfaces.topics", "psmeid_ros.params")
ABOVE_MODEL = ("psmeid_ros.ros", "psmeid_ros.tools", "psmeid_ros.analysis", "psmeid_ros.bag")


def _imports(path: Path) -> set[str]:
    """Every module a file imports (at any depth of the file: lazy imports too)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _of_suite(names: set[str]) -> set[str]:
    return {n for n in names if n == "psmeid_ros" or n.startswith("psmeid_ros.")}


def test_the_parameter_package_imports_only_itself_errors_and_topics() -> None:
    for path in sorted((PKG / "params").glob("*.py")):
        bad = {
            n
            for n in _of_suite(_imports(path))
            if not any(n == m or n.startswith(m + ".") for m in PARAMS_MAY_IMPORT)
        }
        assert not bad, (path.name, bad)
        assert "importlib" not in _imports(path), path.name


def test_the_model_imports_the_parameters_and_nothing_above_it() -> None:
    for path in sorted((PKG / "model").rglob("*.py")):
        names = _of_suite(_imports(path))
        assert not {n for n in names if n.startswith(ABOVE_MODEL)}, path


def test_loading_a_run_imports_no_model_node_or_tool() -> None:
    code = (
        "import sys\n"
        "import psmeid_ros.params.run_config\n"
        "bad = [m for m in sys.modules if m.startswith(('psmeid_ros.model', 'psmeid_ros.ros',"
        " 'psmeid_ros.tools', 'psmeid_ros.analysis', 'psmeid_ros.trigger', 'rclpy'))]\n"
        "print(','.join(sorted(bad)))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == ""


def test_no_module_reads_rclpy_private_parameter_overrides() -> None:
    for path in sorted(PKG.rglob("*.py")):
        assert "._parameter_overrides" not in path.read_text(encoding="utf-8"), path
