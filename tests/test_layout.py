"""The arrow of imports: affordance_core is plain Python and never pulls in Prefect."""

import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "affordance_core"


def test_core_modules_import_without_prefect():
    modules = sorted(".".join(p.relative_to(CORE).with_suffix("").parts).removesuffix(".__init__")
                     for p in CORE.rglob("*.py") if p.stem != "__init__" or p.parent != CORE)
    code = ("import sys\n" + "".join(f"import affordance_core.{m}\n" for m in modules)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] in {'prefect', 'flows', 'tasks', 'storage'})\n"
            + "print(','.join(bad))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""


def test_core_source_names_no_prefect():
    for path in CORE.rglob("*.py"):
        text = path.read_text()
        assert "import prefect" not in text and "from prefect" not in text, path.name
