#!/usr/bin/env bash
# Generate a test certificate authority and the certificates for a two-PC teleimpedance rig.
#
#   deploy/certs/make-test-certs.sh OUT_DIR [FOLLOWER_HOST ...]
#
# Writes into OUT_DIR (created if missing):
#   ca.pem / ca-key.pem                  the test CA (self-signed, 10 years)
#   follower.pem / follower-key.pem      CN=follower; SAN = localhost, 127.0.0.1 and every FOLLOWER_HOST
#   master.pem / master-key.pem          CN=master   (the only CN the follower's ACL lets put commands)
#   observer.pem / observer-key.pem      CN=observer (recorder / latency probe: may subscribe, not command)
#   intruder.pem / intruder-key.pem      CN=intruder (signed by the same CA, so TLS accepts it; the ACL must not)
#   rogue-ca.pem, rogue.pem / rogue-key.pem   a certificate from a different CA (TLS must reject it)
#
# FOLLOWER_HOST entries that look like IPv4/IPv6 addresses become IP SANs, the rest DNS SANs; the master
# checks the follower's name against them when verify_name_on_connect is on.
# Keys are ECDSA P-256 (rustls, which zenoh uses, accepts them; they are fast to generate). These are TEST
# certificates: for a real rig, keep ca-key.pem off both PCs and give each PC only its own key.
set -euo pipefail

out="${1:?usage: make-test-certs.sh OUT_DIR [FOLLOWER_HOST ...]}"
shift || true
mkdir -p "$out"
cd "$out"
umask 077

days_ca=3650
days_leaf=825

new_key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

make_ca() {  # make_ca NAME CN
    new_key "$1-key.pem"
    openssl req -x509 -new -key "$1-key.pem" -sha256 -days "$days_ca" -subj "/CN=$2" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$1.pem"
}

make_leaf() {  # make_leaf NAME CN CA SAN
    local name="$1" cn="$2" ca="$3" san="$4"
    new_key "$name-key.pem"
    openssl req -new -key "$name-key.pem" -subj "/CN=$cn" -out "$name.csr"
    cat > "$name.ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$san
EXT
    openssl x509 -req -in "$name.csr" -CA "$ca.pem" -CAkey "$ca-key.pem" -CAcreateserial \
        -days "$days_leaf" -sha256 -extfile "$name.ext" -out "$name.pem" 2>/dev/null
    rm -f "$name.csr" "$name.ext"
}

san_for() {  # san_for HOST... -> "DNS:a,IP:b"
    local parts=() h
    for h in "$@"; do
        if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then parts+=("IP:$h"); else parts+=("DNS:$h"); fi
    done
    local IFS=,
    echo "${parts[*]}"
}

make_ca ca "teleimpedance test CA"
make_leaf follower follower ca "$(san_for localhost 127.0.0.1 "$@")"
make_leaf master master ca "$(san_for master localhost 127.0.0.1)"
make_leaf observer observer ca "$(san_for observer localhost)"
make_leaf intruder intruder ca "$(san_for intruder localhost)"
make_ca rogue-ca "rogue CA"
make_leaf rogue master rogue-ca "$(san_for master localhost 127.0.0.1)"   # claims CN=master, wrong CA
rm -f ./*.srl
chmod 644 ./*.pem
chmod 600 ./*-key.pem
echo "wrote test CA and certificates to $(pwd)"
