"""The README's plugin example, as the tests read it."""

import re
from pathlib import Path

from reduction.registry import load_plugin

ROOT = Path(__file__).resolve().parents[1]


def readme_plugin_source():
    """The code block after ``<!-- plugin-example -->`` in the README."""
    text = (ROOT / "README.md").read_text()
    match = re.search(r"<!-- plugin-example -->\s*```python\n(.*?)```", text, re.S)
    assert match, "README has no plugin example"
    return match.group(1)


#: Name of the README plugin's strategy.
README_STRATEGY = "keep-heaviest"


def readme_strategy_class():
    """The README plugin's class, executed from the README without registering it anywhere."""
    namespace = {}
    exec(compile(readme_plugin_source(), "README.md plugin example", "exec"), namespace)
    cls = next(v for v in namespace.values() if isinstance(v, type) and getattr(v, "name", "") == README_STRATEGY)
    return cls


def install_readme_plugin(folder):
    path = Path(folder) / "my_strategy.py"
    path.write_text(readme_plugin_source())
    assert load_plugin(path) == [README_STRATEGY]
    return path
