"""PlatformIO pre: script: generate the MAVLink C headers from protocol/tdcr.xml into build/.

The generator itself decides whether anything changed (it rewrites nothing when the XML is
unchanged), so this runs on every build at no cost. The headers are added with -isystem.
"""

import os
import subprocess
import sys

Import("env")  # noqa: F821  (SCons injects Import into extra scripts)

project_dir = env.subst("$PROJECT_DIR")  # noqa: F821
out_dir = os.path.join(project_dir, "build", "mavlink")
generator = os.path.join(project_dir, "protocol", "generate.py")

if not os.path.isfile(generator):
    sys.stderr.write("pio_generate: error: protocol/generate.py is missing\n")
    env.Exit(1)  # noqa: F821

# PlatformIO runs this with the Python it was installed in (the project venv), which has pymavlink.
result = subprocess.run([env.subst("$PYTHONEXE"), generator, "--out", out_dir])  # noqa: F821
if result.returncode != 0:
    sys.stderr.write("pio_generate: error: MAVLink code generation failed (see above)\n")
    env.Exit(1)  # noqa: F821

c_dir = os.path.join(out_dir, "c")
env.Append(CCFLAGS=["-isystem", c_dir])  # noqa: F821
