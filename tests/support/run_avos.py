"""`python tests/support/run_avos.py ARGS...` = `avos ARGS...` with the test plugin registered."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import avos_testkit  # noqa: E402

from avos_core import cli, plugins  # noqa: E402

if __name__ == "__main__":  # worker processes re-import this file (spawn)
    plugins.register_plugin(avos_testkit, "testkit")
    cli.main()
