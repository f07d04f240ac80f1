# Sourced by the character benchmarks. `assimp_characters DIR` installs assimp-utils when it is
# missing, downloads Debian's assimp-testmodels (test/models/X of the assimp repository,
# BSD-3-Clause, the assimp team) into DIR without installing it, writes DIR/BCN_Epileptic.glb
# and DIR/Testwuson.glb with assimp's own GLB exporter, and prints the package's version.
assimp_characters() {
  local dir=$1 name
  if ! command -v assimp > /dev/null; then
    ${SUDO:-$( [ "$(id -u)" = 0 ] || echo sudo )} apt-get install -y assimp-utils >&2
  fi
  (cd "$dir" && apt-get download -q assimp-testmodels > /dev/null && dpkg-deb -x assimp-testmodels_*.deb x)
  for name in BCN_Epileptic Testwuson; do
    assimp export "$dir/x/usr/share/assimp/models/X/$name.X" "$dir/$name.glb" -fglb2 > /dev/null
  done
  dpkg-deb -f "$dir"/assimp-testmodels_*.deb Version
}
