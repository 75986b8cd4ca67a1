#!/usr/bin/env bash
# Generate a test certificate authority and the certificates for a two-PC teleimpedance rig.
#
#   deploy/certs/make-test-certs.sh OUT_DIR [--follower HOST]... [--master HOST]... [FOLLOWER_HOST ...]
#
# Example (the two-PC rig of deploy/README.md: follower 192.168.10.2, master 192.168.10.1):
#   deploy/certs/make-test-certs.sh ./certs --follower 192.168.10.2 --master 192.168.10.1
#
# HOSTs may also come from the environment, space- or comma-separated: FOLLOWER_HOSTS="192.168.10.2 follower.lab"
# MASTER_HOSTS=192.168.10.1. A bare HOST after OUT_DIR is a follower host (the script's older form).
#
# Writes into OUT_DIR (created if missing):
#   ca.pem / ca-key.pem                  the test CA (self-signed, 10 years)
#   follower.pem / follower-key.pem      CN=follower; SAN = follower, localhost, 127.0.0.1 and every follower HOST
#   master.pem / master-key.pem          CN=master;   SAN = master, localhost, 127.0.0.1 and every master HOST
#                                        (the only CN the follower's ACL lets put commands)
#   observer.pem / observer-key.pem      CN=observer (recorder / latency probe: may subscribe, not command)
#   intruder.pem / intruder-key.pem      CN=intruder (signed by the same CA, so TLS accepts it; the ACL must not)
#   rogue-ca.pem, rogue.pem / rogue-key.pem   a certificate from a different CA (TLS must reject it)
#
# Why both hosts matter: every zenoh config here has verify_name_on_connect on, so whoever connects checks the
# listener's certificate names the address it dialled. The master dials the follower (tls/<follower>:7447);
# an observer (teleimpedance record / latency) dials both (tls/<follower>:7447, tls/<master>:7448). A HOST
# that looks like an IPv4/IPv6 address becomes an IP SAN, the rest DNS SANs.
# Keys are ECDSA P-256 (rustls, which zenoh uses, accepts them; they are fast to generate). These are TEST
# certificates: for a real rig, keep ca-key.pem off both PCs and give each PC only its own key.
set -euo pipefail

usage="usage: make-test-certs.sh OUT_DIR [--follower HOST]... [--master HOST]... [FOLLOWER_HOST ...]"
out="${1:?$usage}"
shift
env_hosts="${FOLLOWER_HOSTS:-}"
read -ra follower_hosts <<< "${env_hosts//,/ }"
env_hosts="${MASTER_HOSTS:-}"
read -ra master_hosts <<< "${env_hosts//,/ }"
while (($#)); do
    case "$1" in
        --follower) follower_hosts+=("${2:?--follower needs a host name or IP}"); shift 2 ;;
        --master) master_hosts+=("${2:?--master needs a host name or IP}"); shift 2 ;;
        -h|--help) echo "$usage"; exit 0 ;;
        -*) echo "make-test-certs.sh: unknown option $1 ($usage)" >&2; exit 2 ;;
        *) follower_hosts+=("$1"); shift ;;
    esac
done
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

san_for() {  # san_for HOST... -> "DNS:a,IP:b" (duplicates dropped)
    local parts=() h seen=" "
    for h in "$@"; do
        [[ "$seen" == *" $h "* ]] && continue
        seen+="$h "
        if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then parts+=("IP:$h"); else parts+=("DNS:$h"); fi
    done
    local IFS=,
    echo "${parts[*]}"
}

follower_san="$(san_for follower localhost 127.0.0.1 ${follower_hosts[@]+"${follower_hosts[@]}"})"
master_san="$(san_for master localhost 127.0.0.1 ${master_hosts[@]+"${master_hosts[@]}"})"

make_ca ca "teleimpedance test CA"
make_leaf follower follower ca "$follower_san"
make_leaf master master ca "$master_san"
make_leaf observer observer ca "$(san_for observer localhost)"
make_leaf intruder intruder ca "$(san_for intruder localhost)"
make_ca rogue-ca "rogue CA"
make_leaf rogue master rogue-ca "$(san_for master localhost 127.0.0.1)"   # claims CN=master, wrong CA
rm -f ./*.srl
chmod 644 ./*.pem
chmod 600 ./*-key.pem
echo "wrote test CA and certificates to $(pwd)"
echo "  follower.pem names: $follower_san"
echo "  master.pem names:   $master_san"
