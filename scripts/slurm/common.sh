# Shared by the Slurm scripts of this folder (sourced, never run): where the checkout and its Python are.
#   DENSELIDAR_REPO  the checkout (default: the folder sbatch was called from, $SLURM_SUBMIT_DIR)
#   PYTHON           the interpreter with the project installed (default: the checkout's .venv, else python3)
#   TORCHRUN         torchrun (default: the checkout's .venv/bin/torchrun, else torchrun on PATH)
# sbatch copies a batch script to a spool folder before it runs, so nothing here may use the script's own path.

REPO=${DENSELIDAR_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}
if [[ -z ${PYTHON:-} ]]; then
    if [[ -x $REPO/.venv/bin/python ]]; then PYTHON=$REPO/.venv/bin/python; else PYTHON=python3; fi
fi
if [[ -z ${TORCHRUN:-} ]]; then
    if [[ -x $REPO/.venv/bin/torchrun ]]; then TORCHRUN=$REPO/.venv/bin/torchrun; else TORCHRUN=torchrun; fi
fi

die() {
    echo "error: $*" >&2
    exit 2
}

# has_option NAME ARGS...: whether ARGS hold NAME as "--name value" or "--name=value"
has_option() {
    local name=$1 arg
    shift
    for arg in "$@"; do
        [[ $arg == "$name" || $arg == "$name="* ]] && return 0
    done
    return 1
}
