#!/usr/bin/env bash
# DDS Security material for a run of q followers (Fast DDS builtin plugins:
# PKI-DH authentication, Access-Permissions, AES-GCM-GMAC encryption), one
# identity per process, least privilege, one bundle per host:
#   CA_DIR/identity_ca.pem, identity_ca_key.pem        the identity CA (signs every certificate)
#   CA_DIR/permissions_ca.pem, permissions_ca_key.pem  the permissions CA (signs governance and permissions)
#       CA_DIR (default DIR-ca, beside DIR, never inside it) holds the CA keys:
#       keep it off the robots; no run reads it. An existing CA_DIR is reused
#       (more followers, a lost identity re-issued: the same CA).
#   DIR/host<j>/                 robot j's host bundle: copy DIR/host<j> (only it)
#                                to robot j as <its DIR>/host<j>; it holds
#     identity_ca.pem permissions_ca.pem governance.smime   (certificates, no keys)
#     <identity>/cert.pem key.pem permissions.smime        each process of that host
#   host 0 (the leader): estimator, recorder, tool (any user tool), vision0, executor0, launcher0
#   host j > 0:          vision<j>, executor<j>, launcher<j>, estimator<j> (decentralized runs)
# Certificates: CN=<identity>,O=<ca name>. Governance: every topic with join,
# read and write access control, discovery, liveliness and payload encrypted.
# Permissions (publish / subscribe, in any run's partition formation.*):
#   estimator    commands, leader input, estimates, its health, hello / poses, observations, setpoints,
#                estimates (a decentralized lockstep run paces the leader by them), hello
#   estimator<j> robot j's commands, estimates, its health, hello / robots 0 and j's poses and observations,
#                leader input, setpoints, hello (decentralized: follower j's loop on its own host)
#   recorder     its health, hello / everything
#   tool         setpoints, the tools' health, hello / everything
#   vision<j>    robot j's observations, its health, hello / every pose, hello
#   executor<j>  robot j's pose, its health, hello / robot j's commands, the estimator's health (and
#                decentralized estimator<j>'s), hello
#   launcher0    the run's announcement and start, clock probes / every host's status and clock replies
#   launcher<j>  host j's status and clock replies / the leader's announcement, clock probes
# So a camera cannot write commands, and no process can report another's counters.
# Usage: make_security.sh DIR FOLLOWERS [--ca-name NAME] [--ca CA_DIR]   (NAME: another CA, for tests)
set -euo pipefail
usage() { echo "usage: $0 DIR FOLLOWERS [--ca-name NAME] [--ca CA_DIR]" >&2; exit 2; }
[[ $# -ge 2 ]] || usage
dir=$1 q=$2
shift 2
ca_name=formation ca_dir=${dir%/}-ca
while [[ $# -gt 0 ]]; do
  case $1 in
    --ca-name) ca_name=${2:?}; shift 2 ;;
    --ca) ca_dir=${2:?}; shift 2 ;;
    *) usage ;;
  esac
done
[[ $q =~ ^[0-9]+$ ]] || { echo "$0: FOLLOWERS must be a number (got $q)" >&2; exit 2; }
mkdir -p "$dir" "$ca_dir"
dir=$(cd "$dir" && pwd) ca_dir=$(cd "$ca_dir" && pwd)
[[ $ca_dir/ != "$dir"/* ]] || { echo "$0: the CA directory must not be inside $dir (the bundles are copied to robots)" >&2; exit 2; }
chmod 700 "$ca_dir"
days=3650
ec() { (umask 077; openssl ecparam -name prime256v1 -genkey -noout -out "$1" 2>/dev/null); }
self_signed() {  # key cert subject
  ec "$1"
  openssl req -new -x509 -sha256 -days $days -key "$1" -out "$2" -subj "$3" \
    -addext basicConstraints=critical,CA:TRUE -addext keyUsage=critical,keyCertSign,cRLSign,digitalSignature 2>/dev/null
}
cd "$ca_dir"
[[ -f identity_ca_key.pem ]] || self_signed identity_ca_key.pem identity_ca.pem "/O=$ca_name/CN=$ca_name identity CA"
[[ -f permissions_ca_key.pem ]] || self_signed permissions_ca_key.pem permissions_ca.pem "/O=$ca_name/CN=$ca_name permissions CA"
sign() { openssl smime -sign -text -in "$1" -out "$2" -signer "$ca_dir/permissions_ca.pem" -inkey "$ca_dir/permissions_ca_key.pem"; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"

cat > governance.xml <<'XML'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_domain_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML
sign governance.xml governance.smime

topics() { for t in "$@"; do echo "            <topic>$t</topic>"; done; }
# identity publish-topics... -- subscribe-topics...
identity() {
  local host=$1 id=$2
  shift 2
  local publish=() subscribe=() side=publish
  for t in "$@"; do
    if [[ $t == -- ]]; then side=subscribe; continue; fi
    if [[ $side == publish ]]; then publish+=("$t"); else subscribe+=("$t"); fi
  done
  local out="$dir/host$host/$id"
  mkdir -p "$out"
  ec "$out/key.pem"
  openssl req -new -sha256 -key "$out/key.pem" -subj "/O=$ca_name/CN=$id" -out req.pem 2>/dev/null
  openssl x509 -req -sha256 -days $days -in req.pem -CA "$ca_dir/identity_ca.pem" -CAkey "$ca_dir/identity_ca_key.pem" \
    -CAcreateserial -CAserial "$ca_dir/identity_ca.srl" -out "$out/cert.pem" 2>/dev/null
  cat > permissions.xml <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$id">
      <subject_name>CN=$id,O=$ca_name</subject_name>
      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2035-01-01T00:00:00</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish>
          <topics>
$(topics "${publish[@]}")
          </topics>
          <partitions><partition>formation.*</partition><partition></partition></partitions>
        </publish>
        <subscribe>
          <topics>
$(topics "${subscribe[@]}")
          </topics>
          <partitions><partition>formation.*</partition><partition></partition></partitions>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
XML
  sign permissions.xml "$out/permissions.smime"
}

for ((j = 0; j <= q; j++)); do
  bundle="$dir/host$j"
  mkdir -p "$bundle"
  cp "$ca_dir/identity_ca.pem" "$ca_dir/permissions_ca.pem" governance.smime "$bundle/"
  if ((j == 0)); then
    identity 0 estimator "formation/robot*/command" formation/leader_input formation/estimate \
      formation/health/estimator formation/hello -- "formation/robot*/pose" "formation/robot*/observations" \
      formation/setpoint formation/estimate formation/hello
    identity 0 recorder formation/health/recorder formation/hello -- "formation/*"
    identity 0 tool formation/setpoint formation/health/tool formation/hello -- "formation/*"
  fi
  identity "$j" "vision$j" "formation/robot$j/observations" "formation/health/vision$j" formation/hello -- \
    "formation/robot*/pose" formation/hello
  own_estimator=()  # decentralized, a follower's commands come from its own host's estimator<j>
  ((j > 0)) && own_estimator=("formation/health/estimator$j")
  identity "$j" "executor$j" "formation/robot$j/pose" "formation/health/executor$j" formation/hello -- \
    "formation/robot$j/command" formation/health/estimator "${own_estimator[@]}" formation/hello
  if ((j > 0)); then
    identity "$j" "estimator$j" "formation/robot$j/command" formation/estimate "formation/health/estimator$j" \
      formation/hello -- formation/robot0/pose "formation/robot$j/pose" formation/robot0/observations \
      "formation/robot$j/observations" formation/leader_input formation/setpoint formation/hello
  fi
  # The host's launcher (formation run --host j): the run's start over DDS.
  if ((j == 0)); then
    identity 0 launcher0 formation/launch/leader formation/launch/clock_probe -- \
      "formation/launch/host*" "formation/launch/clock_reply*"
  else
    identity "$j" "launcher$j" "formation/launch/host$j" "formation/launch/clock_reply$j" -- \
      formation/launch/leader formation/launch/clock_probe
  fi
done
echo "security material for robots 0..$q: host bundles in $dir/host0..$q, the CA keys in $ca_dir (keep it off the robots)"
