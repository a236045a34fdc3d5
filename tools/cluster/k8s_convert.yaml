# A distributed pointao conversion on Kubernetes: a plan Job, an Indexed Job
# of one pod a subset (completionMode: Indexed, the subset in
# JOB_COMPLETION_INDEX), and the merge Job. All share the ReadWriteMany
# volume claim `pointao-shared` holding /shared/tiles (the inputs) and
# /shared/work; the image must hold the pointao binary on PATH
# (tools/cluster/Dockerfile builds one). For N subsets set `--subsets`,
# `completions` and the merge's loop bound to N (here 16), then:
#
#   kubectl apply -f k8s_convert.yaml -l step=plan
#   kubectl wait --for=condition=complete --timeout=1h job/pointao-plan
#   kubectl apply -f k8s_convert.yaml -l step=subsets
#   kubectl wait --for=condition=complete --timeout=24h job/pointao-subsets
#   kubectl apply -f k8s_convert.yaml -l step=merge
#
# A failed pod is retried for its index alone (backoffLimitPerIndex); a part
# already complete for the plan is kept, so a retry redoes only what is missing.
apiVersion: batch/v1
kind: Job
metadata:
  name: pointao-plan
  labels: {step: plan}
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: plan
          image: pointao:latest
          command: ["pointao", "plan", "-q", "--force", "/shared/tiles", "-o", "/shared/work/plan.json", "--subsets", "16"]
          resources: {requests: {cpu: "4", memory: 4Gi}}
          volumeMounts: [{name: shared, mountPath: /shared}]
      volumes: [{name: shared, persistentVolumeClaim: {claimName: pointao-shared}}]
---
apiVersion: batch/v1
kind: Job
metadata:
  name: pointao-subsets
  labels: {step: subsets}
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: subset
          image: pointao:latest
          command: ["sh", "-c"]
          args:
            - >-
              exec pointao convert -q --force --plan /shared/work/plan.json --subset "$JOB_COMPLETION_INDEX"
              -o "$(printf /shared/work/part-%05d "$JOB_COMPLETION_INDEX")"
          resources: {requests: {cpu: "8", memory: 8Gi}, limits: {memory: 8Gi}}
          volumeMounts: [{name: shared, mountPath: /shared}]
      volumes: [{name: shared, persistentVolumeClaim: {claimName: pointao-shared}}]
---
apiVersion: batch/v1
kind: Job
metadata:
  name: pointao-merge
  labels: {step: merge}
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: pointao:latest
          command: ["sh", "-c"]
          args:
            - >-
              exec pointao merge -q --force --plan /shared/work/plan.json -o /shared/dataset
              $(i=0; while [ $i -lt 16 ]; do printf '/shared/work/part-%05d ' $i; i=$((i + 1)); done)
          resources: {requests: {cpu: "8", memory: 8Gi}}
          volumeMounts: [{name: shared, mountPath: /shared}]
      volumes: [{name: shared, persistentVolumeClaim: {claimName: pointao-shared}}]
