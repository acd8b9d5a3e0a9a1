# shellcheck shell=bash
# tools/vm/lib.sh: what tools/with-vcan0 and the VM stages in tools/vm/ share.
# Sourced, never run. See tools/README-vm.md.

VM_DIR=$(cd -- "$(dirname -- "$(readlink -f -- "${BASH_SOURCE[0]}")")" && pwd -P)
REPO=$(cd -- "$VM_DIR/../.." && pwd -P)
# Messages name what the user ran: "with-vcan0" when the front end runs a stage.
PROG=${WITH_VCAN0_PROG:-vm/${0##*/}}
VERBOSE=0

err() { printf '%s: %s\n' "$PROG" "$*" >&2; }
die() { err "$*"; exit 125; }
note() { [ "$VERBOSE" = 1 ] && printf '%s: %s\n' "$PROG" "$*" >&2; return 0; }
# A stage's --help is its header comment.
stage_help() { sed -n '2,${/^#/!q;s/^# \{0,1\}//p}' "$0"; }
stage_opts() { # the options of provision, fetch-kernel, build-image
	while [ $# -gt 0 ]; do
		case $1 in
		-v | --verbose) VERBOSE=1 ;;
		-h | --help) stage_help; exit 0 ;;
		*) die "unknown option $1 (see --help)" ;;
		esac
		shift
	done
}

cache_init() { # sets CACHE SETUP_LOG BUSYBOX; creates the cache folder
	CACHE=${DCT_VM_CACHE:-$REPO/.vm}
	# the path goes unquoted into the kernel command line and qemu's options
	case $CACHE in *[[:space:]\"\'\\]*) die "DCT_VM_CACHE path must not contain spaces, quotes or backslashes: $CACHE" ;; esac
	mkdir -p -- "$CACHE" || die "cannot create cache folder $CACHE"
	CACHE=$(cd -- "$CACHE" && pwd -P)
	SETUP_LOG=$CACHE/setup.log
	BUSYBOX=$CACHE/busybox/bin/busybox
}
busybox_ready() { [ -x "$BUSYBOX" ] && [ -f "$CACHE/busybox/.complete" ]; }
kernel_ready() { # sets KDIR KVER VMLINUZ from $CACHE/current-kernel
	local name
	name=$(cat "$CACHE/current-kernel" 2>/dev/null) || return 1
	KDIR=$CACHE/$name
	[ -f "$KDIR/.complete" ] || return 1
	KVER=$(cat "$KDIR/.complete")
	VMLINUZ=$KDIR/boot/vmlinuz-$KVER
	# an uncompressed ELF vmlinux boots through PVH and skips the in-guest
	# decompression of the bzImage (~4 s under TCG)
	[ -f "$KDIR/vmlinux" ] && VMLINUZ=$KDIR/vmlinux
	[ -f "$VMLINUZ" ] && [ -f "$KDIR/lib/modules/$KVER/modules.dep" ]
}

APT_UPDATED=0
apt_update_once() {
	[ "$APT_UPDATED" = 1 ] && return 0
	note "apt-get update"
	DEBIAN_FRONTEND=noninteractive apt-get update -q >>"$SETUP_LOG" 2>&1 ||
		die "apt-get update failed (log: $SETUP_LOG)"
	APT_UPDATED=1
}
setup_lock() { # serialises provisioning between concurrent runs (fd 9)
	exec 9>"$CACHE/.setup.lock"
	flock 9 || die "cannot lock $CACHE/.setup.lock"
	printf '== %s %s\n' "$PROG ${0##*/}" "$(date -u +%FT%TZ)" >>"$SETUP_LOG"
}

# The options of with-vcan0, also taken by tools/vm/run. Sets SETUP FORCE_VM
# TIMEOUT TIMEOUT_SET MEM SMP VERBOSE EXTRA_ENV EXTRA_MODS, and ARGS = CMD.
# The caller defines usage().
isnum() { [[ $1 =~ ^[0-9]+$ ]] && [ "$1" -gt 0 ]; }
# shellcheck disable=SC2034 # the variables are for the sourcing script
parse_opts() {
	SETUP=0 FORCE_VM=0 TIMEOUT=1200 TIMEOUT_SET=0 MEM=2048 SMP=2 VERBOSE=0
	EXTRA_ENV=() EXTRA_MODS=()
	local e m
	while [ $# -gt 0 ]; do
		case $1 in
		--setup) SETUP=1 ;;
		--vm) FORCE_VM=1 ;;
		--timeout) [ $# -ge 2 ] && isnum "$2" || die "--timeout needs a number of seconds"
			TIMEOUT=$2 TIMEOUT_SET=1; shift ;;
		--timeout=*) TIMEOUT=${1#*=} TIMEOUT_SET=1; isnum "$TIMEOUT" || die "--timeout needs a number of seconds" ;;
		--mem) [ $# -ge 2 ] && isnum "$2" || die "--mem needs a number of MB"; MEM=$2; shift ;;
		--mem=*) MEM=${1#*=}; isnum "$MEM" || die "--mem needs a number of MB" ;;
		--smp) [ $# -ge 2 ] && isnum "$2" || die "--smp needs a number"; SMP=$2; shift ;;
		--smp=*) SMP=${1#*=}; isnum "$SMP" || die "--smp needs a number" ;;
		--env) [ $# -ge 2 ] || die "--env needs a variable name"; EXTRA_ENV+=("$2"); shift ;;
		--env=*) EXTRA_ENV+=("${1#*=}") ;;
		--module) [ $# -ge 2 ] || die "--module needs a module name"; EXTRA_MODS+=("$2"); shift ;;
		--module=*) EXTRA_MODS+=("${1#*=}") ;;
		-v | --verbose) VERBOSE=1 ;;
		-h | --help) usage; exit 0 ;;
		--) shift; break ;;
		-*) die "unknown option $1 (see --help)" ;;
		*) break ;;
		esac
		shift
	done
	for e in "${EXTRA_ENV[@]}"; do
		[[ ${e%%=*} =~ ^[A-Za-z_][A-Za-z0-9_]*$ ]] || die "--env: bad variable name '${e%%=*}'"
	done
	for m in "${EXTRA_MODS[@]}"; do
		[[ $m =~ ^[A-Za-z0-9_-]+$ ]] || die "--module: bad module name '$m'"
	done
	if [ "$SETUP" = 1 ]; then
		[ $# -eq 0 ] || die "--setup takes no command"
		VERBOSE=1
	else
		[ $# -gt 0 ] || { usage >&2; exit 125; }
	fi
	ARGS=("$@")
}
