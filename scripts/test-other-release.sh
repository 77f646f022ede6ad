#!/usr/bin/env bash
# `make test-other-release`: the suite on the *other* Debian release (bookworm <-> trixie).
#
# A `debootstrap --variant=minbase` chroot of the other release (cached under
# $SONOFEM_CHROOT_DIR, default /var/cache/sonofem-chroot, rebuilt whenever
# scripts/setup.sh changes), a fresh clone of the commit under test inside it, the
# project's own `scripts/setup.sh` (what `make setup` runs), then `make test-here`
# with an empty form-compiler cache. Needs root (debootstrap, mount).
# Everything mounted is unmounted on exit, failure or Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

say() { printf 'test-other-release: %s\n' "$*"; }
die() { printf 'test-other-release: %s\n' "$*" >&2; exit 2; }

[ "$(id -u)" = 0 ] || die "needs root (debootstrap and mount); run it as root or with sudo"
# shellcheck disable=SC1091
. /etc/os-release
case "${VERSION_CODENAME:-}" in
  bookworm) other=trixie ;;
  trixie) other=bookworm ;;
  *) die "the host is ${PRETTY_NAME:-unknown}; only Debian 12 (bookworm) and 13 (trixie) hosts are supported" ;;
esac
command -v debootstrap >/dev/null || die "debootstrap is missing: run 'make setup' first"

base=${SONOFEM_CHROOT_DIR:-/var/cache/sonofem-chroot}
root=$base/$other
mirror=${SONOFEM_DEBIAN_MIRROR:-http://deb.debian.org/debian}
want=$(sha256sum scripts/setup.sh | cut -c1-16)
commit=$(git rev-parse HEAD)

mounted=()
cleanup() {
  local i
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
    umount -R "${mounted[i]}" 2>/dev/null || umount -R -l "${mounted[i]}" 2>/dev/null || true
  done
  mounted=()
}
trap cleanup EXIT
trap 'cleanup; exit 130' INT
trap 'cleanup; exit 143' TERM

# A run killed hard (SIGKILL, power loss) can leave mounts behind: undo them before anything
# touches the tree, so that `rm -rf` below can never reach the host's /dev, /proc or /sys.
unmount_stale() {
  local m
  for m in $(awk -v r="$root/" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r); do
    umount -R -l "$m" 2>/dev/null || true
  done
  if awk -v r="$root/" 'index($2, r) == 1 {found = 1} END {exit !found}' /proc/mounts; then
    die "mounts under $root remain; unmount them by hand (grep $root /proc/mounts)"
  fi
}
unmount_stale

# 1. The chroot: built once, kept while scripts/setup.sh is unchanged (so a package dropped
#    from the setup script cannot hide in an old chroot).
if [ ! -f "$root/.sonofem-base" ] || [ "$(cat "$root/.sonofem-base")" != "$want" ]; then
  say "building a minbase $other chroot in $root (debootstrap from $mirror)"
  rm -rf "$root" "$root.partial"
  mkdir -p "$base"
  t0=$SECONDS
  # The bare minbase system is kept as a tarball: a changed setup script starts again from
  # it (same packages as debootstrap gives, without downloading them again).
  pristine=$base/$other-minbase.tar
  if [ -f "$pristine" ]; then
    mkdir -p "$root.partial"
    tar -C "$root.partial" -xf "$pristine" || die "cannot unpack $pristine; delete it and rerun"
  else
    debootstrap --variant=minbase --include=make "$other" "$root.partial" "$mirror" \
      > "$base/debootstrap-$other.log" 2>&1 || {
        tail -20 "$base/debootstrap-$other.log" >&2; die "debootstrap $other failed (log: $base/debootstrap-$other.log)"; }
    tar -C "$root.partial" -cf "$pristine.partial" . && mv "$pristine.partial" "$pristine"
  fi
  echo "$want" > "$root.partial/.sonofem-base"
  mv "$root.partial" "$root"
  say "chroot built in $((SECONDS - t0)) s"
fi

# 2. What the chroot needs from the host: name resolution, the CA bundle and pip settings.
cp /etc/resolv.conf "$root/etc/resolv.conf"
# (apt's ca-certificates regenerates /etc/ssl/certs/ca-certificates.crt inside, so the host's
# bundle goes where apt does not write, and pip is pointed at it)
host_ca=/usr/local/share/sonofem-host-ca.crt
mkdir -p "$root/etc/ssl/certs" "$root/usr/local/share"
cp /etc/ssl/certs/ca-certificates.crt "$root$host_ca"
cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
[ -f /etc/pip.conf ] && cp /etc/pip.conf "$root/etc/pip.conf"
if [ -d /etc/xdg/pip ]; then mkdir -p "$root/etc/xdg"; rm -rf "$root/etc/xdg/pip"; cp -r /etc/xdg/pip "$root/etc/xdg/pip"; fi

# 3. A fresh clone of the commit under test (committed work only, as CI sees it).
rm -rf "$root/root/sonofem"
git clone -q --no-hardlinks "$repo" "$root/root/sonofem"
git -C "$root/root/sonofem" checkout -q "$commit"

# 4. Mounts, undone by the trap.
mount -t proc proc "$root/proc"; mounted+=("$root/proc")
mount --rbind /dev "$root/dev"; mount --make-rslave "$root/dev"; mounted+=("$root/dev")
mount --rbind /sys "$root/sys"; mount --make-rslave "$root/sys"; mounted+=("$root/sys")
# apt's downloaded packages live outside the chroot, so a rebuilt chroot installs from them
archives=$base/$other-apt-archives
mkdir -p "$archives/partial" "$root/var/cache/apt/archives"
mount --bind "$archives" "$root/var/cache/apt/archives"; mounted+=("$root/var/cache/apt/archives")

# 5. Setup and the suite inside, with a clean environment and an empty form cache.
envs=(HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
      LANG=C.UTF-8 CI="${CI:-}" DEBIAN_FRONTEND=noninteractive
      PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_DEFAULT_TIMEOUT="${PIP_DEFAULT_TIMEOUT:-180}")
envs+=(PIP_CERT="$host_ca" SSL_CERT_FILE="$host_ca")
for v in http_proxy https_proxy no_proxy HTTP_PROXY HTTPS_PROXY NO_PROXY; do
  [ -n "${!v:-}" ] && envs+=("$v=${!v}")
done
say "commit $(git rev-parse --short HEAD) on $other: scripts/setup.sh, then make test-here"
t0=$SECONDS
chroot "$root" /usr/bin/env -i "${envs[@]}" /bin/bash -c \
  'set -e; cd /root/sonofem; bash scripts/setup.sh; make --no-print-directory test-here'
say "$other passed in $((SECONDS - t0)) s"
