"""SCons builder of the offline native platform: compile with the host's gcc, link a program."""

from SCons.Script import AlwaysBuild, Default, DefaultEnvironment

env = DefaultEnvironment()

# PlatformIO presets generic tool names; let SCons find the host gcc itself, but keep the
# project's flags, which env.Tool() would otherwise reset.
for key in ("CC", "CXX"):
    if key in env:
        del env[key]
saved_cflags = env.get("CFLAGS", [])
saved_cxxflags = env.get("CXXFLAGS", [])
env.Tool("gcc")
env.Tool("g++")
env.Append(CFLAGS=saved_cflags, CXXFLAGS=saved_cxxflags)

program = env.BuildProgram()

size = env.Alias("size", program, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE"))
AlwaysBuild(size)

Default([program])
