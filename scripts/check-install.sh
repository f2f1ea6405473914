#!/usr/bin/env bash
# What a user gets from `cmake --install` and from the .deb, checked as they would meet it:
#   install BUILD_DIR  installs into a fresh prefix; the unit passes systemd-analyze verify and
#                      rates <= 3.0 in `security`; the installed daemon finds its shipped model
#                      (relocatable prefix) and streams; an example client built against the
#                      installed CMake package, and one through pkg-config, receive it.
#   deb BUILD_DIR      builds the .deb with CPack and checks what it holds and depends on.
set -euo pipefail
mode="$1"
build="$(cd "$2" && pwd)"
source_dir="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
fail() { echo "check-install: $*" >&2; exit 1; }

if [ "$mode" = install ]; then
  prefix="$work/prefix"
  cmake --install "$build" --prefix "$prefix" >"$work/install.log"
  unit="$prefix/lib/systemd/system/stereoispd.service"
  grep -q "^ExecStart=$prefix/bin/stereoispd --config $prefix/etc/stereoispd/stereoispd.conf" "$unit" \
    || fail "the unit does not name the installed paths: $(grep ExecStart "$unit")"
  systemd-analyze verify "$unit" || fail "systemd-analyze verify found problems in $unit"
  exposure="$(systemd-analyze security --offline=yes "$unit" 2>&1 | sed -n 's/.*Overall exposure level for stereoispd.service: \([0-9.]*\).*/\1/p')"
  [ -n "$exposure" ] || fail "systemd-analyze security gave no rating"
  echo "check-install: systemd-analyze security exposure $exposure"
  awk -v e="$exposure" 'BEGIN { exit !(e <= 3.0) }' || fail "exposure $exposure is above 3.0"

  # A client against the installed CMake package, and one through pkg-config.
  cmake -S "$prefix/share/doc/stereoisp/examples" -B "$work/example" -G Ninja -DCMAKE_PREFIX_PATH="$prefix" \
    >"$work/example-configure.log" || { cat "$work/example-configure.log"; fail "the example does not configure"; }
  cmake --build "$work/example" >"$work/example-build.log" || { cat "$work/example-build.log"; fail "the example does not build"; }
  PKG_CONFIG_PATH="$prefix/lib/pkgconfig" pkg-config --exists stereoisp-client || fail "pkg-config finds no stereoisp-client"
  # shellcheck disable=SC2046
  g++ -std=c++17 -o "$work/print_stream_pc" "$prefix/share/doc/stereoisp/examples/print_stream.cpp" \
    $(PKG_CONFIG_PATH="$prefix/lib/pkgconfig" pkg-config --cflags --libs stereoisp-client) \
    || fail "the example does not build through pkg-config"

  # The installed daemon, moved prefix and all, with its default (shipped) model.
  mv "$prefix" "$work/moved"
  prefix="$work/moved"
  endpoint="ipc://$work/frames.ipc"
  "$prefix/bin/stereoispd" --source "replay:$source_dir/data/sample/artl_p100.sisp" --rate 10 --loop \
    --publish "$endpoint" --threads 1 2>"$work/daemon.log" &
  daemon=$!
  "$work/example/print_stream" "$endpoint" 6 >"$work/cmake-client.out" || { cat "$work/daemon.log"; fail "the CMake-built client received nothing"; }
  "$work/print_stream_pc" "$endpoint" 6 >"$work/pc-client.out" || fail "the pkg-config-built client received nothing"
  kill -TERM "$daemon"
  wait "$daemon" || fail "the installed daemon did not exit 0 on SIGTERM"
  grep -q "rgb .*: 346x276" "$work/cmake-client.out" || fail "no 346x276 frame: $(cat "$work/cmake-client.out")"
  grep -q "restorer fused-stereonet" "$work/daemon.log" || fail "the installed daemon did not run the learned restorer"
  grep -q "model $prefix/share/stereoisp/models/fused_stereo_u3w16.sispnet" "$work/daemon.log" \
    || fail "the moved daemon did not take the model beside it: $(grep model "$work/daemon.log")"
  echo "check-install: installed tree, unit, CMake package, pkg-config and relocated daemon all work"
elif [ "$mode" = deb ]; then
  (cd "$build" && cpack -G DEB -B "$work/deb" >"$work/cpack.log") || { cat "$work/cpack.log"; fail "cpack failed"; }
  deb="$(ls "$work"/deb/stereoisp_*.deb)"
  dpkg-deb -c "$deb" >"$work/contents"
  for path in ./usr/bin/stereoispd ./usr/bin/stereoisp ./usr/lib/systemd/system/stereoispd.service \
      ./etc/stereoispd/stereoispd.conf ./usr/share/stereoisp/models/realtime_u3w16.sispnet \
      ./usr/include/stereoisp/clients/subscriber.h ./usr/include/stereoisp/stereoisp/v1/messages.pb.h \
      ./usr/lib/cmake/StereoIsp/StereoIspConfig.cmake ./usr/lib/pkgconfig/stereoisp-client.pc \
      ./usr/share/stereoisp/proto/stereoisp/v1/control.proto \
      ./usr/lib/python3/dist-packages/stereoisp/v1/messages_pb2.py; do
    grep -q " $path\$" "$work/contents" || fail "the .deb lacks $path"
  done
  dpkg-deb -I "$deb" >"$work/info"
  grep -q "^ Depends:.*libzmq5" "$work/info" || fail "the .deb does not depend on libzmq5: $(grep Depends "$work/info")"
  dpkg-deb -e "$deb" "$work/control"
  grep -q "addgroup --system stereoisp" "$work/control/postinst" || fail "the postinst makes no stereoisp group"
  mkdir "$work/root" && dpkg-deb -x "$deb" "$work/root"
  grep -q "^ExecStart=/usr/bin/stereoispd --config /etc/stereoispd/stereoispd.conf" \
    "$work/root/usr/lib/systemd/system/stereoispd.service" || fail "the packaged unit names other paths"
  echo "check-install: $(basename "$deb") ($(du -h "$deb" | cut -f1)) holds the daemon, tools, models, unit, config, client library and Python modules"
else
  fail "usage: check-install.sh install|deb BUILD_DIR"
fi
