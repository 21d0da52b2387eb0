#!/usr/bin/env bash
# A certificate authority for one cell and the certificates its TLS links
# use (cell-config/zenoh/tls/router.json5 and client.json5):
#   scripts/make-cell-tls.sh DIR [ROUTER-HOST-OR-IP ...]
# writes DIR/ca.pem (+ ca-key.pem: keep it off the cell's hosts), the
# router's router.pem/router-key.pem (valid for the names "router" and
# "localhost", 127.0.0.1 and every name or address given), and one client
# certificate, client.pem/client-key.pem, for the cell's hosts (mutual TLS).
# Needs openssl. Keys are EC P-256, unencrypted (readable by the service
# account only: chmod 600).
set -euo pipefail
dir=${1:?usage: scripts/make-cell-tls.sh DIR [ROUTER-HOST-OR-IP ...]}
shift
command -v openssl >/dev/null || { echo "make-cell-tls: openssl is needed (apt-get install openssl)" >&2; exit 1; }
mkdir -p "$dir"
cd "$dir"
sans="DNS:router,DNS:localhost,IP:127.0.0.1"
for h in "$@"; do
    if [[ $h =~ ^[0-9.]+$ || $h == *:* ]]; then sans+=",IP:$h"; else sans+=",DNS:$h"; fi
done
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; chmod 600 "$1"; }
key ca-key.pem
openssl req -x509 -new -key ca-key.pem -out ca.pem -days 3650 -subj "/CN=rfa cell CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"
issue() {
    local name=$1 cn=$2 ext=$3
    key "$name-key.pem"
    openssl req -new -key "$name-key.pem" -out "$name.csr" -subj "/CN=$cn"
    openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -out "$name.pem" -days 825 \
        -extfile <(printf '%b' "$ext") 2>/dev/null
    rm -f "$name.csr"
}
issue router router "subjectAltName=$sans\nextendedKeyUsage=serverAuth\nbasicConstraints=CA:FALSE"
issue client rfa-cell-host "subjectAltName=DNS:rfa-cell-host\nextendedKeyUsage=clientAuth\nbasicConstraints=CA:FALSE"
echo "make-cell-tls: $dir: ca.pem, router.pem ($sans), client.pem"
